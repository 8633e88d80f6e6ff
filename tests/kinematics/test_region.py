"""Work region: boxes, segments, unions, keep-outs; the batch form agrees with the scalar one."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from payload_ctrl.errors import InvalidInputError
from payload_ctrl.kinematics import Box, WorkRegion, default_region, forward_batch
from tests.kinematics.strategies import ARM, any_joint_angles, points_m

UNIT = Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), "unit")


def test_default_region_is_the_spec_box():
    (box,) = default_region().allowed
    assert box.lo == (-0.155, -0.155, 0.0)
    assert box.hi == (0.155, 0.155, 0.320)
    assert default_region().keep_out == ()


def test_boundary_is_inside_an_allowed_box():
    assert UNIT.contains((0.0, 1.0, 0.5))
    assert not UNIT.contains((0.0, 1.0 + 1e-12, 0.5))


@pytest.mark.parametrize(
    "lo, hi",
    [((0, 0, 0), (0, 1, 1)), ((0, 0, 0), (1, -1, 1)), ((0, 0, float("nan")), (1, 1, 1))],
)
def test_degenerate_or_nan_boxes_are_refused(lo, hi):
    with pytest.raises(InvalidInputError):
        Box(lo, hi)


def test_an_empty_region_is_refused():
    with pytest.raises(InvalidInputError):
        WorkRegion(allowed=())


def test_segment_through_a_keep_out_is_caught_though_both_ends_are_clear():
    region = WorkRegion((UNIT,), (Box((0.4, 0.4, 0.4), (0.6, 0.6, 0.6), "leg"),))
    assert region.point_violation((0.1, 0.1, 0.1)) is None
    assert region.point_violation((0.9, 0.9, 0.9)) is None
    why = region.segment_violation((0.1, 0.1, 0.1), (0.9, 0.9, 0.9))
    assert why == "enters keep-out box 'leg'"
    assert region.segment_violation((0.1, 0.9, 0.1), (0.9, 0.9, 0.9)) is None


def test_union_of_boxes_covers_a_segment_only_without_gaps():
    left = Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), "left")
    right = Box((1.0, 0.0, 0.0), (2.0, 1.0, 1.0), "right")
    far = Box((1.5, 0.0, 0.0), (2.0, 1.0, 1.0), "far")
    touching = WorkRegion((left, right))
    assert touching.segment_violation((0.5, 0.5, 0.5), (1.5, 0.5, 0.5)) is None
    gap = WorkRegion((left, far))
    assert gap.point_violation((0.5, 0.5, 0.5)) is None
    assert gap.point_violation((1.7, 0.5, 0.5)) is None
    assert gap.segment_violation((0.5, 0.5, 0.5), (1.7, 0.5, 0.5)) == "leaves the allowed region"


def test_l_shaped_union_refuses_the_corner_cut():
    # An L: the straight line between the two arms' ends leaves the union at the inner corner.
    a = Box((0.0, 0.0, 0.0), (1.0, 0.2, 1.0))
    b = Box((0.0, 0.0, 0.0), (0.2, 1.0, 1.0))
    region = WorkRegion((a, b))
    assert region.segment_violation((0.9, 0.1, 0.5), (0.1, 0.9, 0.5)) == "leaves the allowed region"
    assert region.segment_violation((0.9, 0.1, 0.5), (0.1, 0.1, 0.5)) is None


@st.composite
def regions(draw: st.DrawFn) -> WorkRegion:
    def box(name: str) -> Box:
        lo = draw(st.tuples(*[st.floats(-0.3, 0.2)] * 3))
        size = draw(st.tuples(*[st.floats(0.02, 0.4)] * 3))
        return Box(lo, (lo[0] + size[0], lo[1] + size[1], lo[2] + size[2]), name)

    allowed = tuple(box(f"a{i}") for i in range(draw(st.integers(1, 3))))
    keep_out = tuple(box(f"k{i}") for i in range(draw(st.integers(0, 2))))
    return WorkRegion(allowed, keep_out)


@settings(max_examples=60, deadline=None)
@given(regions(), st.lists(any_joint_angles(), min_size=1, max_size=30))
def test_batch_safety_agrees_with_the_scalar_check(region, qs):
    pts = forward_batch(ARM, np.array(qs))
    batch = region.pose_safe_batch(pts)
    for i in range(len(qs)):
        j2, j3, ee = (tuple(map(float, pts[i, k])) for k in range(3))
        assert bool(batch[i]) == (region.pose_violation(j2, j3, ee) is None)
        assert region.pose_safe(j2, j3, ee) == (region.pose_violation(j2, j3, ee) is None)


@given(regions(), points_m(), points_m(), st.floats(0.0, 1.0))
def test_a_safe_segment_has_every_point_safe(region, p0, p1, t):
    if region.segment_violation(p0, p1) is None:
        p = tuple(a + t * (b - a) for a, b in zip(p0, p1, strict=True))
        # Points of the segment are inside up to rounding of the interpolation.
        assert any(
            all(lo - 1e-12 <= v <= hi + 1e-12 for v, lo, hi in zip(p, b.lo, b.hi, strict=True))
            for b in region.allowed
        )
