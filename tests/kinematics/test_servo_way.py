"""The region along the way the servos really go: speeds in whole units, goals in whole ticks.

A way the path check accepts never takes any point of the arm out of the region, however the
servos' speed quantisation bends it; the oracle is ``servo_sim`` (the board's own conversions).
"""

import itertools
import math

import numpy as np
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from payload_ctrl.kinematics import Box, WorkRegion, default_region, forward_batch
from payload_ctrl.kinematics.path import (
    path_violation,
    servo_goal,
    servo_way,
    synchronised_speeds,
)
from tests.kinematics.servo_sim import outside_by, servo_points
from tests.kinematics.strategies import ARM, joint_angles_within_limits

REGION = default_region()
(BOX,) = REGION.allowed
RESOLUTION_M = 1e-5
"""The check's own resolution near a face (path_violation's ``e``, at most 10 um)."""


def _line_box(q_from, q_to) -> Box:
    """The bounding box of the arm's points along the straight joint-space line (the way a
    check of that line alone accepts as touching its faces)."""
    s = np.linspace(0.0, 1.0, 2001)[:, None]
    q = np.asarray(q_from) + s * (np.asarray(q_to) - np.asarray(q_from))
    pts = forward_batch(ARM, q).reshape(-1, 3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    hi = np.maximum(hi, lo + 1e-3)
    return Box(tuple(lo), tuple(hi), "line")


@settings(max_examples=200, deadline=None)
@given(joint_angles_within_limits(), joint_angles_within_limits())
@example(  # sliding along the x = 0.155 m face: the straight line touches it, a corner is out
    (0.0, math.radians(40), math.radians(-70)), (0.25, math.radians(45), math.radians(-75))
)
def test_a_way_accepted_in_a_box_hugging_its_line_keeps_every_point_inside(q_from, q_to):
    region = WorkRegion((_line_box(q_from, q_to),))
    if path_violation(ARM, region, q_from, q_to) is None:
        assert outside_by(servo_points(ARM, q_from, q_to), region.allowed[0]) <= 0.0


@settings(max_examples=200, deadline=None)
@given(joint_angles_within_limits(), joint_angles_within_limits())
def test_a_way_accepted_in_the_default_region_keeps_every_point_inside(q_from, q_to):
    if path_violation(ARM, REGION, q_from, q_to) is None:
        assert outside_by(servo_points(ARM, q_from, q_to), BOX) <= 0.0


@settings(max_examples=150, deadline=None)
@given(joint_angles_within_limits(), joint_angles_within_limits())
def test_a_refusal_is_a_real_exit_or_within_the_resolution(q_from, q_to):
    if path_violation(ARM, REGION, q_from, q_to) is not None:
        assert outside_by(servo_points(ARM, q_from, q_to), BOX) > -RESOLUTION_M


@given(joint_angles_within_limits(), joint_angles_within_limits())
def test_the_way_runs_from_the_start_to_the_goal_ticks_one_joint_stopping_at_each_corner(
    q_from, q_to
):
    way = servo_way(ARM, q_from, q_to)
    assert way[0] == (0.0, q_from)
    times = [t for t, _ in way]
    assert times == sorted(times) and len(way) <= 4
    if len(way) > 1:
        assert way[-1][1] == servo_goal(ARM, q_to)
    speeds = synchronised_speeds(ARM, q_from, q_to)
    for (t0, a), (t1, b) in itertools.pairwise(way):
        for i in range(3):  # each joint at most its speed, and on its way to its goal
            assert abs(b[i] - a[i]) <= speeds[i] * (t1 - t0) + 1e-12
    if len(way) > 2:  # at a corner a joint has arrived
        for _, corner in way[1:-1]:
            assert any(
                math.isclose(c, g, abs_tol=1e-12) for c, g in zip(corner, way[-1][1], strict=True)
            )


@given(joint_angles_within_limits(), joint_angles_within_limits())
def test_speeds_are_whole_servo_units_the_board_sends_unchanged(q_from, q_to):
    from payload_ctrl.board.convert import speed_units
    from payload_ctrl.kinematics.arm import SPEED_UNIT_RAD_S

    for v in synchronised_speeds(ARM, q_from, q_to):
        assert math.isclose(speed_units(v) * SPEED_UNIT_RAD_S, v, rel_tol=1e-12)


def test_a_goal_beyond_the_servos_is_a_refused_way_not_an_error():
    why = path_violation(ARM, REGION, ARM.park_rad, (math.radians(170), 1.0, -1.0))
    assert why is not None and "cannot take this way" in why and "outside 0..1023" in why


def test_speeds_that_cannot_be_sent_are_a_refused_way_not_an_error():
    goal = (0.1, 1.2, -0.9)
    for bad in (0.0, -0.5, math.nan, math.inf):
        why = path_violation(ARM, REGION, ARM.park_rad, goal, speeds=(1.0, bad, 1.0))
        assert why is not None and "need finite speeds > 0" in why


def _box_of(points: np.ndarray, face: int, by_m: float) -> Box:
    """The bounding box of ``points`` (n, 3, 3) with face ``face`` (0..5: -x +x -y +y -z +z)
    moved in by ``by_m`` (m; negative: out)."""
    flat = points.reshape(-1, 3)
    lo, hi = flat.min(axis=0), flat.max(axis=0)
    axis, upper = divmod(face, 2)
    hi = np.maximum(hi, lo + 1e-4)  # a flat side (all points on one plane) gets some depth
    if upper:
        hi[axis] -= by_m
    else:
        lo[axis] += by_m
    return Box(tuple(lo), tuple(hi), "cut")


@settings(max_examples=200, deadline=None)
@given(
    joint_angles_within_limits(),
    joint_angles_within_limits(),
    st.integers(0, 5),
    st.floats(0.00005, 0.002),
    st.floats(0.0, 1.0),
)
@example(  # the slide along the x face: the corner of the servos' way is what reaches x max
    (0.0, math.radians(40), math.radians(-70)),
    (0.25, math.radians(45), math.radians(-75)),
    1,
    0.00005,
    1.0,
)
def test_a_box_that_cuts_the_servos_way_is_refused_and_one_that_clears_it_is_not(
    q_from, q_to, face, by_m, shorten
):
    q_to = tuple(a + shorten * (b - a) for a, b in zip(q_from, q_to, strict=True))  # short too
    points = servo_points(ARM, q_from, q_to)
    flat = points.reshape(-1, 3)
    assume(np.ptp(flat[:, face // 2]) > by_m)  # the cut leaves a box
    cut = WorkRegion((_box_of(points, face, by_m),))
    assert path_violation(ARM, cut, q_from, q_to) is not None
    room = 2 * RESOLUTION_M  # the check's resolution, and the oracle's sampling
    grown = WorkRegion((Box(tuple(flat.min(axis=0) - room), tuple(flat.max(axis=0) + room)),))
    assert path_violation(ARM, grown, q_from, q_to) is None
