"""A step round a face: where the straight way to a goal leaves the region, the next goal that
keeps the slowest joint turning toward the goal at its speed limit and bends the others so the
way stays inside.

The straight joint-space way (every joint paced to arrive together) is one of many ways that
arrive as early: any way on which the joint with the longest travel time turns at its limit all
along does, the others free within their own limits. Near a face the straight way can bulge
out of the region where another of them stays in (an arm unfolding toward a side face: turning
joint 1 first keeps the end-effector off the face). ``detour_step`` tries the others' steps
toward, not at all, and away from the goal, and takes the step that leaves the least time to
the goal, checked as every way is (``way_violation``).
"""

from __future__ import annotations

import math

from payload_ctrl.kinematics.arm import ArmModel
from payload_ctrl.kinematics.path import (
    PART_CLEARANCE_M,
    inset_region,
    paced_speeds,
    path_violation,
    safe_part_of_line,
    servo_goal,
    synchronised_speeds,
    way_violation,
    within_half_tick,
)
from payload_ctrl.kinematics.region import WorkRegion
from payload_ctrl.kinematics.starts import WayStarts
from payload_ctrl.vectors import Vec3

LEAD_S = 0.15
"""How far ahead (s) a step takes the slowest joint: three periods of a 20 Hz hold, so a
re-solve that comes late finds it still turning."""
DETOUR_TRIES = 1
"""How many steps, the best first, are checked from where the servos may be (each check can
cost tens of ms near a face)."""
BENDS = (1.0, 0.5, 0.0, -0.5)
"""The other joints' steps, as fractions of the most each can turn toward the goal in the step
(negative: away from it)."""


def detour_step(
    arm: ArmModel, region: WorkRegion, starts: WayStarts, q_to: Vec3, lead_s: float = LEAD_S
) -> tuple[Vec3, Vec3] | None:
    """The next goal (rad) and its speeds (rad/s, whole units) toward ``q_to`` from the servos
    in ``starts``: the slowest joint ``lead_s`` (s) on at its limit (less where it arrives),
    the others along the straight line, else bent by ``BENDS``. Of the steps whose way from the
    measured pose stays ``PART_CLEARANCE_M`` inside while the servos turn (inside when they
    stand), the one that leaves the least time to ``q_to`` (to the ms; the straight line's
    first, then the bends in order) is checked from where the servos may be, ``DETOUR_TRIES``
    at most. None when none passes."""
    q_from = starts.measured
    limits = arm.max_speeds_rad_s
    delta = (q_to[0] - q_from[0], q_to[1] - q_from[1], q_to[2] - q_from[2])
    slowest = max(range(3), key=lambda i: abs(delta[i]) / limits[i])
    whole_s = abs(delta[slowest]) / limits[slowest]
    step_s = min(lead_s, whole_s)
    if not step_s > 0.0:
        return None
    others = [i for i in range(3) if i != slowest]
    along = step_s / whole_s
    f1, f2, f3 = q_from
    line: Vec3 = (f1 + along * delta[0], f2 + along * delta[1], f3 + along * delta[2])
    candidates = [line]  # the straight line's own step
    for bend_a in BENDS:
        for bend_b in BENDS:
            q = list(q_from)
            q[slowest] = q_from[slowest] + math.copysign(limits[slowest] * step_s, delta[slowest])
            for i, bend in zip(others, (bend_a, bend_b), strict=True):
                most = min(abs(delta[i]), limits[i] * step_s)
                q[i] = q_from[i] + bend * math.copysign(most, delta[i] if delta[i] else 1.0)
                lo, hi = arm.limits[i]
                q[i] = min(hi, max(lo, q[i]))
            candidates.append((q[0], q[1], q[2]))
    clear = inset_region(region, PART_CLEARANCE_M) if starts.turning else region
    target_ticks = servo_goal(arm, q_to)
    tried: list[tuple[int, int, Vec3, Vec3]] = []
    for order, pose in enumerate(candidates):
        ticks = servo_goal(arm, pose)
        if within_half_tick(q_from, ticks) or ticks == target_ticks:
            continue  # no move, or the straight way's own goal (refused)
        speeds = paced_speeds(arm, q_from, pose, step_s)
        if path_violation(arm, clear, q_from, pose, include_start=False, speeds=speeds):
            continue
        left = max(abs(q_to[i] - pose[i]) / limits[i] for i in range(3))
        tried.append((math.floor(left * 1000.0), order, pose, speeds))
    tried.sort(key=lambda t: t[:2])
    for _, _, pose, speeds in tried[:DETOUR_TRIES]:
        if way_violation(arm, region, starts, pose, speeds=speeds, include_start=False) is None:
            return pose, speeds
    return None


def step_toward(
    arm: ArmModel, region: WorkRegion, starts: WayStarts, q_to: Vec3
) -> tuple[Vec3, Vec3, bool] | None:
    """Where a refused straight way to ``q_to`` goes on: a step round the face (``detour_step``;
    True), else the safe part of the line (``path.safe_part_of_line``; False), with the speeds
    (rad/s) its way was checked at. None when neither passes."""
    step = detour_step(arm, region, starts, q_to)
    if step is not None:
        return step[0], step[1], True
    part = safe_part_of_line(arm, region, starts, q_to)
    if part is None:
        return None
    return part, synchronised_speeds(arm, starts.measured, part), False
