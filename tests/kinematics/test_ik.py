"""Inverse kinematics: FK(IK(p)) = p, IK(FK(q)) contains q, the two paths agree, edge cases."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from payload_ctrl.kinematics import Branch, forward, forward_batch, inverse, inverse_batch
from payload_ctrl.kinematics.forward import joint_frames
from tests.kinematics.strategies import ARM, any_joint_angles, joint_angles_within_limits, points_m


def angle_diff(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2 * math.pi))


@given(any_joint_angles())
def test_fk_of_every_ik_solution_is_the_target(q):
    p = forward(ARM, q).end_effector
    sols = inverse(ARM, *p)
    # The pose's own branch always exists; the other one only when it is within reach too.
    assert len(sols) in (2, 4)
    for s in sols:
        assert forward(ARM, s.q).end_effector == pytest.approx(p, abs=1e-9)


@given(joint_angles_within_limits())
def test_ik_of_fk_contains_the_pose(q):
    p = forward(ARM, q).end_effector
    sols = inverse(ARM, *p, t1_hint=q[0])
    best = min(max(angle_diff(a, b) for a, b in zip(s.q, q, strict=True)) for s in sols)
    assert best < 1e-6


@given(points_m())
def test_unreachable_points_give_no_solution_never_nan(p):
    sols = inverse(ARM, *p)
    rho = math.hypot(p[0], p[1])
    reach_a = math.hypot(rho - ARM.a1, p[2] - ARM.d1)
    reach_b = math.hypot(rho + ARM.a1, p[2] - ARM.d1)
    lo, hi = abs(ARM.a2 - ARM.a3), ARM.a2 + ARM.a3
    expected = 2 * (lo - 1e-9 <= reach_a <= hi + 1e-9) + 2 * (lo - 1e-9 <= reach_b <= hi + 1e-9)
    if min(abs(reach_a - lo), abs(reach_a - hi), abs(reach_b - lo), abs(reach_b - hi)) > 1e-9:
        assert len(sols) == expected
    for s in sols:
        assert all(math.isfinite(v) for v in s.q)


@settings(max_examples=50)
@given(st.lists(points_m(), min_size=1, max_size=40), st.floats(-3.0, 3.0))
def test_batch_path_agrees_with_plain_floats(points, hint):
    q_batch, ok = inverse_batch(ARM, np.array(points), hint)
    for i, p in enumerate(points):
        sols = inverse(ARM, p[0], p[1], p[2], t1_hint=hint)
        labels = [s.label for s in sols]
        for k, label in enumerate(["A-", "A+", "B-", "B+"]):
            assert bool(ok[i, k]) == (label in labels)
            if label in labels:
                s = sols[labels.index(label)]
                np.testing.assert_allclose(q_batch[i, k], s.q, rtol=0, atol=1e-12)
            else:
                assert np.isnan(q_batch[i, k]).all()


@settings(max_examples=50)
@given(st.lists(any_joint_angles(), min_size=1, max_size=20))
def test_forward_batch_agrees_with_forward(qs):
    batch = forward_batch(ARM, np.array(qs))
    for i, q in enumerate(qs):
        pose = forward(ARM, q)
        np.testing.assert_allclose(batch[i], np.array(pose), rtol=0, atol=1e-12)


@given(any_joint_angles())
def test_closed_form_equals_the_dh_product(q):
    frames = joint_frames(ARM, q)
    pose = forward(ARM, q)
    np.testing.assert_allclose(frames[1][:3, 3], pose.joint2, atol=1e-12)
    np.testing.assert_allclose(frames[2][:3, 3], pose.joint3, atol=1e-12)
    np.testing.assert_allclose(frames[3][:3, 3], pose.end_effector, atol=1e-12)


def test_on_the_joint1_axis_t1_keeps_the_hint():
    sols = inverse(ARM, 0.0, 0.0, 0.25, t1_hint=math.radians(-40))
    assert [s.branch for s in sols] == [Branch.A, Branch.A, Branch.B, Branch.B]
    assert sols[0].q[0] == pytest.approx(math.radians(-40))
    assert sols[2].q[0] == pytest.approx(math.radians(140))
    for s in sols:
        assert forward(ARM, s.q).end_effector == pytest.approx((0.0, 0.0, 0.25), abs=1e-12)


def test_at_full_stretch_the_two_elbows_meet():
    p = forward(ARM, (0.3, 0.4, 0.0)).end_effector
    a_minus, a_plus = inverse(ARM, *p)[:2]
    assert a_minus.q == pytest.approx(a_plus.q, abs=1e-6)
    assert a_minus.q == pytest.approx((0.3, 0.4, 0.0), abs=1e-6)


def test_beyond_reach_is_empty_in_both_paths():
    assert inverse(ARM, 0.5, 0.0, 0.0) == []
    q, ok = inverse_batch(ARM, np.array([[0.5, 0.0, 0.0]]))
    assert not ok.any()
    assert np.isnan(q).all()
