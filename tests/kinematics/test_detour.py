"""A step round a face (``detour_step``): where the straight way to a goal bulges out of the
region, a step whose way stays in, as early to the goal as the slowest joint allows."""

import itertools
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from payload_ctrl.kinematics import choose_solution, default_region, forward_batch
from payload_ctrl.kinematics.detour import LEAD_S, detour_step, step_toward
from payload_ctrl.kinematics.path import (
    path_violation,
    servo_goal,
    servo_way,
    way_violation,
)
from payload_ctrl.kinematics.starts import Turning, WayStarts
from tests.kinematics.strategies import ARM, joint_angles_within_limits

REGION = default_region()
UNFOLDING = (-0.072, 1.5, -1.315)
"""The arm near its parking pose, unfolding toward a target beside the box's +x face."""
BESIDE_THE_FACE = (0.15, 0.058, 0.255)
"""Where it meets the target (arm frame, m): 5 mm inside the face."""


def _goal() -> tuple[float, float, float]:
    solution = choose_solution(ARM, REGION, BESIDE_THE_FACE, UNFOLDING).solution
    assert solution is not None
    return solution.q


def _farthest_x(q_from, q_to, speeds) -> float:
    """The end-effector's largest x (m) along the servos' way, sampled densely."""
    way = servo_way(ARM, q_from, q_to, speeds)
    poses = [
        np.asarray(a) + s * (np.asarray(b) - np.asarray(a))
        for (_, a), (_, b) in itertools.pairwise(way)
        for s in np.linspace(0.0, 1.0, 400)
    ]
    return float(forward_batch(ARM, np.asarray(poses))[:, 2, 0].max())


def test_an_arm_unfolding_beside_a_face_goes_round_it_at_full_speed():
    goal = _goal()
    starts = WayStarts(UNFOLDING)
    why = way_violation(ARM, REGION, starts, goal, include_start=False)
    assert why is not None and "outside the allowed region" in why  # the straight way bulges
    step = detour_step(ARM, REGION, starts, goal)
    assert step is not None
    pose, speeds = step
    assert way_violation(ARM, REGION, starts, pose, speeds=speeds, include_start=False) is None
    assert _farthest_x(UNFOLDING, pose, speeds) <= REGION.allowed[0].hi[0]
    # joint 3 has the longest way (1.8 rad at its 1.57 rad/s): it turns at its limit all the step
    slowest = 2
    turned = abs(pose[slowest] - UNFOLDING[slowest])
    assert math.isclose(turned, ARM.max_speeds_rad_s[slowest] * LEAD_S, rel_tol=1e-9)
    # and the step leaves no more time to the goal than the straight way would after it
    left = max(abs(g - p) / v for g, p, v in zip(goal, pose, ARM.max_speeds_rad_s, strict=True))
    straight = max(
        abs(g - q) / v for g, q, v in zip(goal, UNFOLDING, ARM.max_speeds_rad_s, strict=True)
    )
    assert left <= straight - LEAD_S + 1e-9


def _walk(q_from, q_to, steps=80):
    """Re-solved after every step from the goal ticks it ends at (the servos at rest), as a hold
    does (``step_toward``): the time it took (s), and whether it got to ``q_to``."""
    here, spent = servo_goal(ARM, q_from), 0.0
    for _ in range(steps):
        starts = WayStarts(here)
        if way_violation(ARM, REGION, starts, q_to, include_start=False) is None:
            return spent + ARM.travel_time_s(here, q_to), True
        step = step_toward(ARM, REGION, starts, q_to)
        if step is None:
            return spent, False
        pose, speeds, _ = step
        spent += servo_way(ARM, here, pose, speeds)[-1][0]
        here = servo_goal(ARM, pose)
    return spent, False


def test_a_joint_1_sweep_along_a_face_follows_the_line_until_it_bends():
    """Bending the other joints to their goal first would sweep joint 1 with the arm already in
    its final shape, along the face, into a pose with no way on (a second reader's case): the
    step follows the straight line wherever it can, and the arm gets there."""
    q_from, q_to = (-1.245, 1.322, -0.595), (2.114, 0.912, 0.198)
    assert way_violation(ARM, REGION, WayStarts(q_from), q_to, include_start=False) is not None
    spent, arrived = _walk(q_from, q_to)
    assert arrived
    assert spent <= ARM.travel_time_s(q_from, q_to) * 1.2


def test_steps_taken_one_after_another_reach_the_goal_as_early_as_the_straight_way():
    """Re-solved after every step from where it ends (the servos at rest), the arm gets to the
    goal in the straight way's time: the slowest joint never waits."""
    goal = _goal()
    here, spent = UNFOLDING, 0.0
    for _ in range(40):
        if max(abs(g - h) for g, h in zip(goal, here, strict=True)) < 1e-3:
            break
        starts = WayStarts(here)
        if way_violation(ARM, REGION, starts, goal, include_start=False) is None:
            spent += ARM.travel_time_s(here, goal)
            here = goal
            break
        step = detour_step(ARM, REGION, starts, goal)
        assert step is not None, f"stuck at {here}"
        pose, speeds = step
        spent += servo_way(ARM, here, pose, speeds)[-1][0]
        here = pose
    assert here == goal
    assert spent <= ARM.travel_time_s(UNFOLDING, goal) * 1.03  # whole speed units round


@settings(max_examples=120, deadline=None)
@given(
    joint_angles_within_limits(),
    joint_angles_within_limits(),
    st.one_of(st.none(), joint_angles_within_limits()),
)
def test_a_step_passes_from_wherever_the_servos_may_be(q_from, q_to, turning_to):
    """Whatever the start, the goal and a goal the servos may still be turning to: a step given
    is checked from where they may be, and moves toward the goal's slowest joint."""
    if path_violation(ARM, REGION, q_from, q_from) is not None:
        return  # a start outside the region: nothing is checked from it
    turning = () if turning_to is None else (Turning(turning_to, (0.5, 0.5, 0.5)),)
    starts = WayStarts.for_arm(ARM, q_from, turning)
    step = detour_step(ARM, REGION, starts, q_to)
    if step is None:
        return
    pose, speeds = step
    assert way_violation(ARM, REGION, starts, pose, speeds=speeds, include_start=False) is None
    for i, (lo, hi) in enumerate(ARM.limits):
        assert lo <= pose[i] <= hi
    times = [abs(b - a) / v for a, b, v in zip(q_from, q_to, ARM.max_speeds_rad_s, strict=True)]
    slowest = times.index(max(times))
    assert (pose[slowest] - q_from[slowest]) * (q_to[slowest] - q_from[slowest]) > 0.0
