"""Is the way there safe? The work region checked along a joint-space straight line.

The board drives all three servos at once with speeds scaled so that they arrive together
(``synchronised_speeds``), so the arm follows the straight line from ``q_from`` to ``q_to`` in
joint space (to within the servos' speed quantisation). Checking only the goal would let the arm
sweep through a propeller on the way; this module samples that line finely enough that no point of
the arm moves more than ``max_step_m`` between samples.
"""

from __future__ import annotations

import math

from payload_ctrl.kinematics.arm import TICK_RAD, ArmModel
from payload_ctrl.kinematics.region import WorkRegion
from payload_ctrl.vectors import Vec3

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
    a1, _, a2, a3 = arm.lengths_m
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
    finite = math.isfinite
    if not (finite(f1) and finite(f2) and finite(f3) and all(map(finite, q_to))):
        return f"not a finite pose: {q_from} -> {q_to}"
    d_1, d_2, d_3 = q_to[0] - f1, q_to[1] - f2, q_to[2] - f3
    a1, d1, a2, a3 = arm.lengths_m
    sweep = sweep_rate_m(arm, (d_1, d_2, d_3))
    box = region.single_box_bounds
    if box is not None and not finite(sweep + d1):
        # the margin below takes min() of differences, which skips NaN: only finite numbers
        # may take that way (an overflow merely takes the general check)
        box = None
    cos, sin = math.cos, math.sin
    steps = max(1, math.ceil(sweep / max_step_m)) if finite(sweep) else 1
    s = 0.0
    k = 0
    while True:
        t1, t2, t3 = f1 + s * d_1, f2 + s * d_2, f3 + s * d_3
        c1, s1 = cos(t1), sin(t1)
        r3 = a1 + a2 * cos(t2)
        z3 = d1 + a2 * sin(t2)
        r = r3 + a3 * cos(t2 + t3)
        ex, ey, ez = r * c1, r * s1, z3 + a3 * sin(t2 + t3)
        jx, jy = r3 * c1, r3 * s1  # joint 3 (its z is z3)
        kx, ky = a1 * c1, a1 * s1  # joint 2 (its z is d1)
        if box is None:
            safe = region.pose_safe((kx, ky, d1), (jx, jy, z3), (ex, ey, ez))
        else:
            x0, y0, z0, x1, y1, z1 = box
            # how far inside the box the closest of the three points is (< 0: outside);
            # for one convex box the pose is safe exactly when this is >= 0
            margin = min(
                ex - x0, x1 - ex, ey - y0, y1 - ey, ez - z0, z1 - ez,
                jx - x0, x1 - jx, jy - y0, y1 - jy, z3 - z0, z1 - z3,
                kx - x0, x1 - kx, ky - y0, y1 - ky, d1 - z0, z1 - d1,
            )  # fmt: skip
            safe = margin >= 0.0
        if not safe and (include_start or s > 0.0):
            why = region.pose_violation((kx, ky, d1), (jx, jy, z3), (ex, ey, ez))
            return f"on the way at {s:.0%}: {why}"
        if s >= 1.0 or sweep == 0.0:
            return None
        if box is None:
            k += 1
            s = k / steps
            continue
        s = min(1.0, s + max(margin, max_step_m) / sweep)


def safe_part_of_line(
    arm: ArmModel, region: WorkRegion, q_from: Vec3, q_to: Vec3, halvings: int = 6
) -> Vec3 | None:
    """A pose on the line ``q_from`` -> ``q_to`` (rad) whose way from ``q_from`` is safe.

    For a goal whose straight way leaves the region: the farthest pose found by halving the
    fraction ``halvings`` times whose whole way from ``q_from`` passes ``path_violation`` (the
    start excluded, as for a pose the arm is already in). None when even the shortest tried
    part is refused, or when it would move no joint by more than half a servo tick.
    """
    lo, hi = 0.0, 1.0
    d = (q_to[0] - q_from[0], q_to[1] - q_from[1], q_to[2] - q_from[2])
    best: Vec3 | None = None
    for _ in range(halvings):
        mid = 0.5 * (lo + hi)
        q = (q_from[0] + mid * d[0], q_from[1] + mid * d[1], q_from[2] + mid * d[2])
        if path_violation(arm, region, q_from, q, include_start=False) is None:
            lo, best = mid, q
        else:
            hi = mid
    if best is None or max(abs(b - a) for a, b in zip(q_from, best, strict=True)) < TICK_RAD / 2:
        return None
    return best


def synchronised_speeds(arm: ArmModel, q_from: Vec3, q_to: Vec3) -> Vec3:
    """Joint speeds (rad/s) that bring every joint to ``q_to`` at the same time.

    The slowest joint (travel / its speed limit) sets the time; the others are slowed to match,
    but never below one servo speed unit.
    """
    duration = arm.travel_time_s(q_from, q_to)
    v1, v2, v3 = arm.max_speeds_rad_s
    if duration <= 0.0:
        return (v1, v2, v3)
    lowest = MIN_SPEED_RAD_S
    return (
        min(v1, max(lowest, abs(q_to[0] - q_from[0]) / duration)),
        min(v2, max(lowest, abs(q_to[1] - q_from[1]) / duration)),
        min(v3, max(lowest, abs(q_to[2] - q_from[2]) / duration)),
    )
