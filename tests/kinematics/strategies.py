"""Hypothesis strategies shared by the kinematics tests."""

import math

from hypothesis import strategies as st

from payload_ctrl.kinematics import default_arm

ARM = default_arm()


def joint_angles_within_limits() -> st.SearchStrategy[tuple[float, float, float]]:
    """Poses inside the default arm's effective limits (rad)."""
    (l1, h1), (l2, h2), (l3, h3) = ARM.limits
    return st.tuples(
        st.floats(l1, h1, allow_nan=False),
        st.floats(l2, h2, allow_nan=False),
        st.floats(l3, h3, allow_nan=False),
    )


def any_joint_angles() -> st.SearchStrategy[tuple[float, float, float]]:
    """Any pose with angles in (-pi, pi) and an elbow that is not folded flat."""
    a = st.floats(-math.pi + 1e-6, math.pi - 1e-6, allow_nan=False)
    return st.tuples(a, a, a).filter(lambda q: abs(math.sin(q[2])) > 1e-3)


def points_m(span: float = 0.4) -> st.SearchStrategy[tuple[float, float, float]]:
    """Points in a cube around the arm (m)."""
    c = st.floats(-span, span, allow_nan=False)
    return st.tuples(c, c, c)
