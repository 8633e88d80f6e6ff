"""path_violation and segment_violation at the edges a one-line bug would move."""

import math

import pytest

from payload_ctrl.kinematics import Box, WorkRegion, forward
from payload_ctrl.kinematics.path import MAX_STEP_M, path_violation, servo_goal
from tests.kinematics.strategies import ARM

UNIT = Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), "unit")


def _points(q):
    pose = forward(ARM, q)
    return [pose.joint2, pose.joint3, pose.end_effector]


def _box_around(points, grow=0.0):
    lo = tuple(min(p[i] for p in points) - grow for i in range(3))
    hi = tuple(max(p[i] for p in points) + grow for i in range(3))
    return Box(lo, hi)


@pytest.mark.parametrize("which_end", [0, 1])
def test_a_segment_with_either_end_outside_one_box_leaves_it(which_end):
    ends = [(0.5, 0.5, 0.5), (1.5, 0.5, 0.5)]
    if which_end == 0:
        ends.reverse()
    region = WorkRegion((UNIT,))
    assert region.segment_violation(ends[0], ends[1]) == "leaves the allowed region"
    assert WorkRegion((UNIT, UNIT)).segment_violation(ends[0], ends[1]) is not None


@pytest.mark.parametrize("bulge_mm", [2.5, 4.0, 8.0, 15.0])
def test_a_turn_whose_arc_bulges_out_between_two_safe_ends_is_refused(bulge_mm):
    """Turning joint 1 from -a to +a swings every point out by r (1 - cos a) mid-way: a box
    whose faces touch both ends is left, by a few millimetres, for a short stretch."""
    q0 = (0.0, math.radians(60), math.radians(-30))
    r = math.hypot(*_points(q0)[2][:2])
    a = math.acos(1.0 - bulge_mm / 1000 / r)
    # on whole ticks, so that the servos' way is this line (joint 1 alone turns)
    start, goal = servo_goal(ARM, (-a, q0[1], q0[2])), servo_goal(ARM, (a, q0[1], q0[2]))
    ends = _points(start) + _points(goal)
    region = WorkRegion((_box_around(ends),))
    for q in (start, goal):
        assert region.pose_violation(*_points(q)) is None
    assert path_violation(ARM, region, start, goal) is not None
    assert path_violation(ARM, WorkRegion(region.allowed * 2), start, goal) is not None
    # and with room for the bulge the same turn is safe
    roomy = WorkRegion((_box_around(ends, bulge_mm / 1000 + MAX_STEP_M),))
    assert path_violation(ARM, roomy, start, goal) is None


def test_a_way_that_leaves_only_at_its_goal_is_refused():
    start = servo_goal(ARM, (0.3, math.radians(40), math.radians(-20)))  # joint 2 alone turns
    goal = servo_goal(ARM, (0.3, math.radians(70), math.radians(-20)))
    along = [
        p
        for k in range(96)
        for p in _points(tuple(s + k / 100 * (g - s) for s, g in zip(start, goal, strict=True)))
    ]
    box = _box_around(along, 0.0)  # the first 95 % inside; the goal a few mm beyond a face
    region = WorkRegion((box,))
    assert region.pose_violation(*_points(goal)) is not None
    assert path_violation(ARM, region, start, goal) is not None
    assert path_violation(ARM, region, start, goal, include_start=False) is not None
    assert path_violation(ARM, WorkRegion((box, box)), start, goal) is not None


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("where", range(6))
def test_a_non_finite_pose_is_never_a_safe_way(bad, where):
    q = [0.0, math.radians(60), math.radians(-30), 0.1, math.radians(50), math.radians(-20)]
    q[where] = bad
    big = WorkRegion((Box((-9, -9, -9), (9, 9, 9)),))
    for region in (big, WorkRegion(big.allowed * 2)):
        why = path_violation(ARM, region, tuple(q[:3]), tuple(q[3:]))  # type: ignore[arg-type]
        assert why is not None and "not a finite pose" in why


@pytest.mark.parametrize("before, after", [(0.3, 0.6), (0.5, 0.5), (0.7, 0.2), (0.25, 0.9)])
@pytest.mark.parametrize("beyond_mm", [0.02, 0.05, 0.2])
def test_a_short_graze_past_a_face_mid_way_is_refused(before, after, beyond_mm):
    """Joint 3 alone turns: the end-effector's arc (radius a3, at the full sweep rate) passes a
    face by a fraction of a millimetre for a few millimetres of its way, between two safe ends:
    only a check that steps finely near the face sees it."""
    t1, t2 = 0.3, math.radians(50)
    t1, t2 = servo_goal(ARM, (t1, t2, 0.0))[:2]  # on whole ticks: joint 3 alone turns
    start, goal = servo_goal(ARM, (t1, t2, -t2 - before)), servo_goal(ARM, (t1, t2, -t2 + after))
    along = [
        p
        for k in range(401)
        for p in _points(tuple(s + k / 400 * (g - s) for s, g in zip(start, goal, strict=True)))
    ]
    box = _box_around(along, 0.001)
    apex = _points((t1, t2, -t2))[2][0]
    region = WorkRegion((Box(box.lo, (apex - beyond_mm / 1000, box.hi[1], box.hi[2])),))
    for q in (start, goal):
        assert region.pose_violation(*_points(q)) is None
    assert path_violation(ARM, region, start, goal) is not None
    assert path_violation(ARM, WorkRegion(region.allowed * 2), start, goal) is not None
