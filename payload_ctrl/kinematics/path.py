"""Is the way there safe? The work region checked along a joint-space straight line.

The board drives all three servos at once with speeds scaled so that they arrive together
(``synchronised_speeds``), so the arm follows the straight line from ``q_from`` to ``q_to`` in
joint space (to within the servos' speed quantisation). Checking only the goal would let the arm
sweep through a propeller on the way; this module samples that line finely enough that no point of
the arm moves more than ``max_step_m`` between samples.
"""

from __future__ import annotations

import math

from payload_ctrl.kinematics.arm import ArmModel
from payload_ctrl.kinematics.region import WorkRegion

Vec3 = tuple[float, float, float]

MAX_STEP_M = 0.002
"""Largest distance (m) any point of the arm moves between two checked poses near a boundary
(and everywhere, for regions of several boxes or with keep-outs)."""
MIN_SPEED_RAD_S = 0.0117
"""Slowest commanded joint speed (rad/s): one AX-12A speed unit (0.111 RPM)."""


def sweep_rate_m(arm: ArmModel, dq: Vec3) -> float:
    """Bound (m) on how far any point of the arm moves along the line ``q + s dq``, s in [0, 1].

    A point moves ``r_i |dq_i|`` for joint ``i`` at distance ``r_i`` from its axis; from the
    base axis every point is within ``a1 + a2 + a3``, from joint 2's within ``a2 + a3``, from
    joint 3's within ``a3``.
    """
    a1, a2, a3 = arm.a1, arm.a2, arm.a3
    return (a1 + a2 + a3) * abs(dq[0]) + (a2 + a3) * abs(dq[1]) + a3 * abs(dq[2])


def path_violation(
    arm: ArmModel,
    region: WorkRegion,
    q_from: Vec3,
    q_to: Vec3,
    max_step_m: float = MAX_STEP_M,
    include_start: bool = True,
) -> str | None:
    """None when every pose on the joint-space line ``q_from`` -> ``q_to`` is safe, else why not.

    The end poses are included (the first only with ``include_start``). In a single-box region
    (convex: the links are inside when their end points are) the step adapts: from a pose whose
    points are ``m`` inside the box the next checked pose is where no point can have moved more
    than ``max(m, max_step_m)``, so the points provably stay inside in between, except within
    ``max_step_m`` of a face where the line is sampled every ``max_step_m``. Other regions are
    sampled every ``max_step_m``.
    """
    f1, f2, f3 = q_from
    d_1, d_2, d_3 = q_to[0] - f1, q_to[1] - f2, q_to[2] - f3
    sweep = sweep_rate_m(arm, (d_1, d_2, d_3))
    a1, d1, a2, a3 = arm.a1, arm.d1, arm.a2, arm.a3
    box = region.single_box_bounds
    steps = max(1, math.ceil(sweep / max_step_m))
    s = 0.0
    k = 0
    while True:
        t1, t2, t3 = f1 + s * d_1, f2 + s * d_2, f3 + s * d_3
        c1, s1 = math.cos(t1), math.sin(t1)
        r3 = a1 + a2 * math.cos(t2)
        z3 = d1 + a2 * math.sin(t2)
        r = r3 + a3 * math.cos(t2 + t3)
        ee = (r * c1, r * s1, z3 + a3 * math.sin(t2 + t3))
        j2 = (a1 * c1, a1 * s1, d1)
        j3 = (r3 * c1, r3 * s1, z3)
        if not region.pose_safe(j2, j3, ee) and (include_start or s > 0.0):
            why = region.pose_violation(j2, j3, ee)
            return f"on the way at {s:.0%}: {why}"
        if s >= 1.0 or sweep == 0.0:
            return None
        if box is None:
            k += 1
            s = k / steps
            continue
        x0, y0, z0, x1, y1, z1 = box
        margin = min(
            ee[0] - x0, x1 - ee[0], ee[1] - y0, y1 - ee[1], ee[2] - z0, z1 - ee[2],
            j3[0] - x0, x1 - j3[0], j3[1] - y0, y1 - j3[1], j3[2] - z0, z1 - j3[2],
            j2[0] - x0, x1 - j2[0], j2[1] - y0, y1 - j2[1], j2[2] - z0, z1 - j2[2],
        )  # fmt: skip
        s = min(1.0, s + max(margin, max_step_m) / sweep)


def synchronised_speeds(arm: ArmModel, q_from: Vec3, q_to: Vec3) -> Vec3:
    """Joint speeds (rad/s) that bring every joint to ``q_to`` at the same time.

    The slowest joint (travel / its speed limit) sets the time; the others are slowed to match,
    but never below one servo speed unit.
    """
    duration = arm.travel_time_s(q_from, q_to)
    limits = [j.max_speed_rad_s for j in arm.joints]
    if duration <= 0.0:
        return (limits[0], limits[1], limits[2])
    speeds = [
        min(limit, max(MIN_SPEED_RAD_S, abs(b - a) / duration))
        for a, b, limit in zip(q_from, q_to, limits, strict=True)
    ]
    return (speeds[0], speeds[1], speeds[2])
