"""Ways checked from where the servos may be (``WayStarts``, ``path.way_violation``).

The servos turn each joint at its own speed, so a new goal can land while the arm is at a pose
that mixes the joints of the measured pose and of a goal it was turning to. The oracle here is
the simulated servos (``servo_sim``), started where an earlier goal's way had taken them.
"""

import itertools
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from payload_ctrl.board.convert import speed_units
from payload_ctrl.kinematics import Box, WorkRegion, default_region, forward_batch
from payload_ctrl.kinematics.path import (
    box_corners,
    paced_speeds,
    path_violation,
    safe_part_of_line,
    servo_goal,
    synchronised_speeds,
    way_violation,
)
from payload_ctrl.kinematics.starts import READ_GAP_S, Turning, WayStarts
from tests.kinematics.servo_sim import RAD_S_PER_UNIT, goal_ticks_pose, outside_by, servo_points
from tests.kinematics.strategies import ARM, joint_angles_within_limits
from tests.kinematics.test_servo_way import RESOLUTION_M

REGION = default_region()
(BOX,) = REGION.allowed


def along(q_from, q_to, speeds, t_s) -> tuple[float, float, float]:
    """Where ideal servos are (rad) ``t_s`` (s; or one a joint) into their way from ``q_from``
    to ``q_to``'s goal ticks at ``speeds`` (rad/s)."""
    rate = np.array([speed_units(v) for v in speeds]) * RAD_S_PER_UNIT
    start = np.asarray(q_from, dtype=float)
    travel = np.asarray(goal_ticks_pose(ARM, q_to)) - start
    q = start + np.sign(travel) * np.minimum(rate * np.asarray(t_s), np.abs(travel))
    return (float(q[0]), float(q[1]), float(q[2]))


def test_a_way_from_a_pose_mixing_the_starts_joints_is_refused():
    measured = (0.3279, 1.0485, -0.1249)
    before = (0.3148, 1.0436, -0.0766)  # sent 60 ms before with the pacing below
    goal = (0.3690, 1.0029, -0.1039)
    old, new = paced_speeds(ARM, measured, before, 0.075), paced_speeds(ARM, measured, goal, 0.125)
    starts = WayStarts.for_arm(ARM, measured, (Turning(servo_goal(ARM, before), old),))
    for start in starts.poses:  # the way from each of them stays inside
        assert path_violation(ARM, REGION, start, goal, speeds=new) is None
        assert outside_by(servo_points(ARM, start, goal, new), BOX) < 0.0
    there = along(measured, before, old, 0.060)  # joint 1 arrived, joints 2 and 3 not yet
    assert outside_by(servo_points(ARM, there, goal, new), BOX) > 0.4e-3, "the oracle: it leaves"
    why = way_violation(ARM, REGION, starts, goal, new)
    assert why is not None and why.startswith("from where the servos may be")


def test_a_box_with_a_joint_of_no_span_has_half_the_corners():
    corners, margin = box_corners(ARM, (0.1, 0.9, -0.3), (0.1, 0.95, -0.3))
    assert corners == ((0.1, 0.9, -0.3), (0.1, 0.95, -0.3)) and 0.0 < margin < 1e-4
    assert box_corners(ARM, (0.1, 0.9, -0.3), (0.1, 0.9, -0.3)) == (((0.1, 0.9, -0.3),), 0.0)


@settings(max_examples=300, deadline=None)
@given(
    joint_angles_within_limits(),
    st.tuples(*[st.floats(-0.1, 0.1)] * 3),
    st.tuples(*[st.floats(0.0, 1.0)] * 3),
)
def test_every_pose_in_the_box_is_within_the_margin_of_the_corners_hull(q, span, where):
    """The margin's bound: each coordinate of each point inside the box is within ``margin`` of
    the corners' values of it (so a convex region holding the corners' poses ``margin`` inside
    holds the whole box)."""
    lo = (q[0] - abs(span[0]), q[1] - abs(span[1]), q[2] - abs(span[2]))
    corners, margin = box_corners(ARM, lo, q)
    inside = tuple(a + w * (b - a) for a, b, w in zip(lo, q, where, strict=True))
    at_corners = forward_batch(ARM, np.array(corners))  # (corners, 3 points, 3 coordinates)
    at = forward_batch(ARM, np.array([inside]))[0]
    assert np.all(at >= at_corners.min(axis=0) - margin - 1e-12)
    assert np.all(at <= at_corners.max(axis=0) + margin + 1e-12)


def gap_m(q) -> float:
    """How far (m) the arm's points at ``q`` are inside the box (< 0: outside)."""
    points = forward_batch(ARM, np.array([q]))[0]
    return float(np.minimum(points - np.asarray(BOX.lo), np.asarray(BOX.hi) - points).min())


def near_a_face(rng: np.random.Generator, around=None, sd: float = 0.0):
    """A pose (rad) inside the box within 2 mm of a face: anywhere within the joint limits, or
    ``around`` a pose, each joint ``sd`` (rad) off it."""
    (l1, h1), (l2, h2), (l3, h3) = ARM.limits
    while True:
        if around is None:
            q = (rng.uniform(l1, h1), rng.uniform(l2, h2), rng.uniform(l3, h3))
        else:
            x, y, z = np.add(around, rng.normal(0.0, sd, 3))
            q = (float(x), float(y), float(z))
        within = all(lo <= x <= hi for x, (lo, hi) in zip(q, ARM.limits, strict=True))
        if within and 0.0 <= gap_m(q) < 2e-3:
            return q


def test_no_way_passed_from_the_starts_leaves_the_box_from_where_the_servos_are():
    """Seeded search, a hold sliding along a face: a goal ``before`` sent from the measured
    pose, a new goal landing some ms into that way, each sent with its own pacing (so the joints
    run out of step). Whenever the check from the two starts passes, the servos' way from where
    they really are stays inside. (Checked from the measured pose and the goal alone, about 1 in
    100 of these ways leaves.)"""
    rng = np.random.default_rng(1)
    passed = 0
    for _ in range(600):
        measured = near_a_face(rng)
        before = near_a_face(rng, measured, 0.02)
        goal = near_a_face(rng, measured, 0.03)
        old = paced_speeds(ARM, measured, before, rng.uniform(0.04, 0.15))
        new = paced_speeds(ARM, measured, goal, rng.uniform(0.04, 0.15))
        if path_violation(ARM, REGION, measured, before, speeds=old) is not None:
            continue  # never sent
        starts = WayStarts.for_arm(ARM, measured, (Turning(servo_goal(ARM, before), old),))
        if way_violation(ARM, REGION, starts, goal, new) is not None:
            continue
        passed += 1
        for t_s in (0.02, 0.04, 0.06, 0.08, rng.uniform(0.0, 0.1)):
            gaps = rng.uniform(*READ_GAP_S, 2)  # joint 2 read a gap after joint 1, joint 3 after
            there = along(measured, before, old, np.maximum(0.0, t_s - np.cumsum([0, *gaps])))
            way = servo_points(ARM, there, goal, new, n=400)
            assert outside_by(way, BOX) < RESOLUTION_M, (measured, before, goal, t_s)
    assert passed > 150, "the search must try enough passed ways"


def test_the_corners_are_every_mix_of_the_joints_extremes():
    corners, _ = box_corners(ARM, (0.0, 0.4, -0.5), (0.2, 0.7, -0.3))
    assert set(corners) == set(itertools.product((0.0, 0.2), (0.4, 0.7), (-0.5, -0.3)))


SPEEDS = (0.5, 1.0, 0.25)
ORIGIN = (0.0, 0.0, 0.0)


def test_a_joint_turning_to_one_goal_is_where_its_speed_took_it():
    starts = WayStarts.for_arm(ARM, ORIGIN, (Turning((0.1, -0.2, 0.0), SPEEDS),))
    lo, hi = starts.reach_box(((0.1, 0.1),))  # landing 0.1 s after joint 1's reading
    assert lo[0] == hi[0] == 0.05
    assert math.isclose(hi[1], -1.0 * (0.1 - READ_GAP_S[1]))  # joint 2 read 2-5 ms later
    assert math.isclose(lo[1], -1.0 * (0.1 - READ_GAP_S[0]))
    assert lo[2] == hi[2] == 0.0, "its goal is where it stands"
    assert starts.reach_box(((1.0, math.inf),)) == ((0.1, -0.2, 0.0), (0.1, -0.2, 0.0))


def test_the_joints_share_the_moment_the_next_goal_landed():
    turning = (Turning((0.1, 0.1, 0.0), SPEEDS), Turning((-0.1, -0.1, 0.0), (1.0, 1.0, 1.0)))
    starts = WayStarts.for_arm(ARM, ORIGIN, turning)
    lo, hi = starts.reach_box(starts.first_cell())
    assert lo[:2] == (-0.1, -0.1) and hi[:2] == (0.1, 0.1), "any schedule: anywhere between"
    lo, hi = starts.reach_box(((0.1, 0.1), (0.05, 0.05)))  # 0.1 s to the first, 0.05 s back
    assert math.isclose(lo[0], 0.0, abs_tol=1e-12) and math.isclose(hi[0], 0.0, abs_tol=1e-12)


def test_a_goal_sent_at_speeds_not_known_is_reached_at_anything_up_to_the_limits():
    starts = WayStarts.for_arm(ARM, ORIGIN, (Turning((0.5, 0.0, 0.0), None),))
    lo, hi = starts.reach_box(((0.1, 0.1),))
    assert hi[0] == min(0.5, ARM.max_speeds_rad_s[0] * 0.1) and lo[0] < 0.002


def test_a_cell_splits_first_where_its_goal_surely_arrived_then_in_halves():
    starts = WayStarts.for_arm(ARM, ORIGIN, (Turning((0.1, -0.2, 0.0), SPEEDS),))
    arrived = starts.arrived_s(0)
    assert arrived == 0.2 + 2 * READ_GAP_S[1]  # joint 1: 0.1 rad at 0.5 rad/s, read first
    halves = starts.split(starts.first_cell())
    assert halves == (((0.0, arrived),), ((arrived, math.inf),))
    assert starts.split(halves[1]) is None, "the servos stand on the goal"
    assert starts.split(halves[0]) == (((0.0, arrived / 2),), ((arrived / 2, arrived),))


SCHEDULE_SPEEDS = [(0.3, 1.0, 0.6), (1.0, 0.2, 0.5), (0.05, 0.7, 1.2)]


@settings(max_examples=200, deadline=None)
@given(
    joint_angles_within_limits(),
    st.lists(
        st.tuples(st.tuples(*[st.floats(-0.3, 0.3)] * 3), st.floats(0.0, 0.4)),
        min_size=1,
        max_size=3,
    ),
    st.tuples(*[st.floats(*READ_GAP_S)] * 2),
    st.integers(0, 6),
)
def test_ideal_servos_under_any_schedule_stay_in_the_box_of_the_cell_that_holds_it(
    q, schedule, gaps, splits
):
    """Goals replacing one another after the given times, each servo read a gap after the one
    before: at the landing every joint is inside ``reach_box`` of the first cell, and of the
    half holding the schedule after each split."""
    turning = tuple(
        Turning(tuple(a + d for a, d in zip(q, offset, strict=True)), SCHEDULE_SPEEDS[k % 3])
        for k, (offset, _) in enumerate(schedule)
    )
    starts = WayStarts.for_arm(ARM, q, turning)
    times = [t for _, t in schedule]
    where = []
    for i in range(3):
        x = q[i]
        for k, t_s in enumerate(times):
            t = max(0.0, t_s - (0.0, gaps[0], gaps[0] + gaps[1])[i]) if k == 0 else t_s
            goal, v = turning[k].goal[i], SCHEDULE_SPEEDS[k % 3][i]
            x += math.copysign(min(v * t, abs(goal - x)), goal - x)
        where.append(x)
    cell = starts.first_cell()
    for _ in range(splits + 1):
        lo, hi = starts.reach_box(cell)
        for i in range(3):
            assert lo[i] - 1e-12 <= where[i] <= hi[i] + 1e-12
        halves = starts.split(cell)
        if halves is None:
            break
        cell = next(
            h for h in halves if all(a <= t <= b for (a, b), t in zip(h, times, strict=True))
        )


def test_the_safe_part_of_a_refused_line_passes_from_wherever_the_servos_may_be():
    """A goal beyond a face while the servos dash to an earlier goal: the part of the line
    ``safe_part_of_line`` gives passes ``way_violation`` from where they may be, not only from
    the measured pose (found here for some of the seeded cases, refused for others)."""
    rng = np.random.default_rng(7)
    parts = 0
    for _ in range(150):
        measured = near_a_face(rng)
        before = near_a_face(rng, measured, 0.15)  # a dash at full pace
        old = paced_speeds(ARM, measured, before, 0.0)
        beyond = tuple(float(x) for x in np.add(measured, 3.0 * np.subtract(before, measured)))
        starts = WayStarts.for_arm(ARM, measured, (Turning(servo_goal(ARM, before), old),))
        part = safe_part_of_line(ARM, REGION, starts, (beyond[0], beyond[1], beyond[2]))
        if part is None:
            continue
        parts += 1
        assert way_violation(ARM, REGION, starts, part, include_start=False) is None
    assert parts > 20


def test_with_a_keep_out_the_way_from_a_goal_in_flight_is_still_checked():
    """A region with a keep-out is not convex: no margin bounds the box by its middle or its
    corners, so the ways from the goals in flight themselves are checked, as before. A 4 mm
    keep-out on the way from a goal in flight: never accepted."""
    rng = np.random.default_rng(1)
    safe = REGION.allowed[0]
    tried = 0
    for _ in range(600):
        measured, in_flight, goal = (
            (
                float(rng.uniform(-1, 1)),
                float(rng.uniform(0.3, 1.5)),
                float(rng.uniform(-2.4, -0.8)),
            )
            for _ in range(3)
        )
        new = synchronised_speeds(ARM, measured, goal)
        ticks = servo_goal(ARM, in_flight)
        plain = WorkRegion((safe,))
        if any(path_violation(ARM, plain, q, goal, speeds=new) for q in (measured, ticks)):
            continue
        way = servo_points(ARM, ticks, goal, new, n=50)
        point = way[int(rng.integers(5, 45)), 2]
        keep = Box(tuple(point - 0.002), tuple(point + 0.002), "keep")
        region = WorkRegion((safe,), (keep,))
        if path_violation(ARM, region, measured, goal, speeds=new) is not None:
            continue
        tried += 1
        starts = WayStarts.for_arm(
            ARM, measured, (Turning(ticks, synchronised_speeds(ARM, measured, in_flight)),)
        )
        assert way_violation(ARM, region, starts, goal, new) is not None
    assert tried > 20
