"""Is the way there safe? The work region checked along the way the servos really take.

The board sends each servo the goal's nearest tick as its Goal Position and a Moving Speed in
whole AX-12A units (0.111 RPM, ``SPEED_UNIT_RAD_S``). ``synchronised_speeds`` picks the units that
bring the joints to the goal nearly together, but a whole number of units cannot make them
arrive exactly together: each servo turns at its own speed until it arrives, so the way is a
polyline in joint space (``servo_way``), up to three straight legs with a corner where each joint
but the last arrives. Sliding along a face, the straight line touches it while a corner of the
polyline is beyond it. ``path_violation`` checks each leg, finely enough that no point of the
arm can leave the region between two checked poses (the bounds in its docstring).
"""

from __future__ import annotations

import functools
import itertools
import math

from payload_ctrl.errors import InvalidInputError
from payload_ctrl.kinematics.arm import SPEED_UNIT_RAD_S, TICK_RAD, ArmModel
from payload_ctrl.kinematics.region import WorkRegion
from payload_ctrl.kinematics.starts import WayStarts
from payload_ctrl.vectors import Vec3

MAX_STEP_M = 0.002
"""Largest distance (m) any point of the arm moves between two checked poses near a boundary
(and everywhere, for regions of several boxes or with keep-outs)."""


FOLDED_SPAN_M = 1e-6
"""A joint whose values in a ``start_box`` move no point of the arm more than this (m) is taken
at the middle of them: two corners fewer a joint, half its sweep added to the margin."""


def joint_radii_m(arm: ArmModel) -> Vec3:
    """How far (m) any point of the arm can be from each joint's axis: from the base axis every
    point is within ``a1 + a2 + a3``, from joint 2's within ``a2 + a3``, from joint 3's within
    ``a3``."""
    a1, _, a2, a3 = arm.lengths_m
    return (a1 + a2 + a3, a2 + a3, a3)


def sweep_rate_m(arm: ArmModel, dq: Vec3) -> float:
    """Bound (m) on how far any point of the arm moves along the line ``q + s dq``, s in [0, 1]:
    ``r_i |dq_i|`` for joint ``i`` (``joint_radii_m``)."""
    r1, r2, r3 = joint_radii_m(arm)
    return r1 * abs(dq[0]) + r2 * abs(dq[1]) + r3 * abs(dq[2])


def in_speed_units(speed_rad_s: float) -> float:
    """``speed_rad_s`` as the servo turns when sent it: the nearest whole number of Moving Speed
    units, at least one (the board's ``speed_units``), in rad/s."""
    return max(1, round(speed_rad_s / SPEED_UNIT_RAD_S)) * SPEED_UNIT_RAD_S


def synchronised_speeds(arm: ArmModel, q_from: Vec3, q_to: Vec3) -> Vec3:
    """Joint speeds (rad/s, whole servo speed units) that bring the joints to ``q_to`` together,
    as nearly as whole units can: the slowest joint (travel / its speed limit) sets the time,
    the others are slowed to match (``paced_speeds`` over that time)."""
    return paced_speeds(arm, q_from, q_to, arm.travel_time_s(q_from, q_to))


def paced_speeds(arm: ArmModel, q_from: Vec3, q_to: Vec3, duration_s: float) -> Vec3:
    """Joint speeds (rad/s, whole servo speed units) that bring each joint to ``q_to`` in
    ``duration_s`` (s), each capped at its speed limit and never below one unit; every joint at
    its limit when ``duration_s`` <= 0. A joint that cannot make it in time arrives late."""
    v1, v2, v3 = arm.max_speeds_rad_s
    if not duration_s > 0.0:
        return (in_speed_units(v1), in_speed_units(v2), in_speed_units(v3))
    return (
        in_speed_units(min(v1, abs(q_to[0] - q_from[0]) / duration_s)),
        in_speed_units(min(v2, abs(q_to[1] - q_from[1]) / duration_s)),
        in_speed_units(min(v3, abs(q_to[2] - q_from[2]) / duration_s)),
    )


def within_half_tick(a: Vec3, b: Vec3) -> bool:
    """Whether poses ``a`` and ``b`` (rad) are within half a servo tick in every joint: the
    servos could not tell them apart."""
    return max(abs(a[0] - b[0]), abs(a[1] - b[1]), abs(a[2] - b[2])) < TICK_RAD / 2


def servo_goal(arm: ArmModel, q: Vec3) -> Vec3:
    """The joint angles (rad) of the goal ticks the board is sent for ``q`` (each joint's
    ``goal_tick``); raises InvalidInputError for an angle beyond the servo's range."""
    j1, j2, j3 = arm.joints
    return (
        j1.tick_to_angle(j1.goal_tick(q[0])),
        j2.tick_to_angle(j2.goal_tick(q[1])),
        j3.tick_to_angle(j3.goal_tick(q[2])),
    )


def servo_way(
    arm: ArmModel, q_from: Vec3, q_to: Vec3, speeds: Vec3 | None = None
) -> list[tuple[float, Vec3]]:
    """The way the servos take from ``q_from`` to ``q_to`` (rad), sent with ``speeds`` (rad/s,
    whole units; default ``synchronised_speeds``): ``(time s, pose)`` at its start, at each
    corner (a joint arrives and stops) and at the goal ticks (``servo_goal``), where the last
    joint arrives.

    Each servo turns at its speed straight to its goal tick (the AX-12A's joint mode, e-Manual
    Moving Speed), so between two corners the way is a straight joint-space line.
    """
    g1, g2, g3 = servo_goal(arm, q_to)
    v1, v2, v3 = synchronised_speeds(arm, q_from, q_to) if speeds is None else speeds
    if not (v1 > 0.0 and v2 > 0.0 and v3 > 0.0 and math.isfinite(v1 + v2 + v3)):
        raise InvalidInputError(f"joint speeds {(v1, v2, v3)} rad/s: need finite speeds > 0")
    f1, f2, f3 = q_from
    d1, d2, d3 = abs(g1 - f1), abs(g2 - f2), abs(g3 - f3)
    times = sorted((d1 / v1, d2 / v2, d3 / v3))
    way: list[tuple[float, Vec3]] = [(0.0, q_from)]
    last = times[2]
    if last == 0.0:
        return way
    copysign = math.copysign
    for t in times[:2]:
        if way[-1][0] < t < last:
            corner = (
                f1 + copysign(min(v1 * t, d1), g1 - f1),
                f2 + copysign(min(v2 * t, d2), g2 - f2),
                f3 + copysign(min(v3 * t, d3), g3 - f3),
            )
            way.append((t, corner))
    way.append((last, (g1, g2, g3)))
    return way


def path_violation(
    arm: ArmModel,
    region: WorkRegion,
    q_from: Vec3,
    q_to: Vec3,
    max_step_m: float = MAX_STEP_M,
    include_start: bool = True,
    speeds: Vec3 | None = None,
    margin_m: float = 0.0,
) -> str | None:
    """None when every pose on the servos' way ``q_from`` -> ``q_to`` (``servo_way``: to the goal
    ticks at ``speeds``, default ``synchronised_speeds``, leg by leg) is safe, else why not.

    The end poses are included (the first only with ``include_start``). In a single-box region
    (convex: the links are inside when their end points are) the step adapts: from a pose whose
    points are ``m`` inside the box the next checked pose is where no point can have moved more
    than ``max(m, max_step_m)``, so with ``m >= max_step_m`` the points provably stay inside in
    between. Nearer a face, where the line is sampled every ``max_step_m``, a checked pose must be
    ``e = max_step_m^2 W / (4 S)`` inside (``S`` the leg's ``sweep_rate_m``, ``W`` its summed
    joint travel; ``e`` <= 10 um): every coordinate of a point has a second derivative along the
    leg of at most ``2 W S``, so it strays at most ``e`` from the chord between two checked poses
    (a leg shorter than ``max_step_m`` has ``S`` for ``max_step_m``). A way that starts
    (unchecked) within ``e`` of a face may graze it by that much. In a single box every point
    must keep ``margin_m`` (m) inside as well. Other regions are sampled every ``max_step_m``.
    """
    finite = math.isfinite
    if not (all(map(finite, q_from)) and all(map(finite, q_to))):
        return f"not a finite pose: {q_from} -> {q_to}"
    try:
        way = servo_way(arm, q_from, q_to, speeds)
    except InvalidInputError as error:
        return f"the servos cannot take this way: {error}"
    box = region.single_box_bounds
    if box is not None:
        # every pose of the way is within each joint's travel of the start, so no point gets
        # farther from where it starts than the sweep bound of that travel (one check, mostly)
        goal = way[-1][1]
        travel = (goal[0] - q_from[0], goal[1] - q_from[1], goal[2] - q_from[2])
        if _box_margin(box, _pose_points(arm, q_from)) >= sweep_rate_m(arm, travel) + margin_m:
            return None
    if len(way) == 1:  # no joint moves: the start is the whole way
        return _leg_violation(
            arm, region, q_from, q_from, max_step_m, include_start, 0.0, 0.0, margin_m
        )
    total = way[-1][0]
    for k in range(1, len(way)):
        (t0, a), (t1, b) = way[k - 1], way[k]
        why = _leg_violation(
            arm,
            region,
            a,
            b,
            max_step_m,
            include_start or k > 1,
            t0 / total,
            (t1 - t0) / total,
            margin_m,
        )
        if why is not None:
            return why
    return None


def box_corners(arm: ArmModel, lo: Vec3, hi: Vec3) -> tuple[tuple[Vec3, ...], float]:
    """The corners (rad) of the joint box ``lo`` .. ``hi``, and the margin (m) the way from
    each corner must keep inside a single-box region for the ways from every pose in the box to
    stay inside it.

    Along a new way each joint's value at a time ``t`` is a monotone function of where it began
    (toward its goal by at most its speed times ``t``), so the ways from the box fill, at ``t``,
    the box whose corners are the corners' ways at ``t``, no wider than the first. Inside a box
    of spans ``w_i`` each coordinate of a point is within ``sum r_i w_i^2 / 8`` of a convex
    combination of its values at the corners (linear interpolation along one joint at a time;
    along joint ``i`` the second derivative is at most the point's distance ``r_i`` from that
    axis, ``joint_radii_m``), and the box in space is convex. A joint spanning under
    ``FOLDED_SPAN_M`` of sweep is taken at its middle, with half its sweep in the margin.
    """
    values: list[tuple[float, ...]] = []
    margin = 0.0
    for low, high, radius in zip(lo, hi, joint_radii_m(arm), strict=True):
        span = high - low
        if radius * span <= FOLDED_SPAN_M:
            values.append((0.5 * (low + high),))
            margin += radius * span / 2.0
        else:
            values.append((low, high))
            margin += radius * span * span / 8.0
    corners = tuple((a, b, c) for a, b, c in itertools.product(*values))
    return corners, margin


MAX_SPLITS = 9
"""How many times ``way_violation`` splits a cell of schedules whose joint box is refused, along
any one line of splits, before it refuses the way."""
MAX_CELLS = 48
"""The most cells ``way_violation`` checks for one way (1 to 9 path checks each) before it
refuses it, not settled."""


def way_violation(
    arm: ArmModel,
    region: WorkRegion,
    starts: WayStarts,
    q_to: Vec3,
    speeds: Vec3 | None = None,
    include_start: bool = True,
) -> str | None:
    """``path_violation`` from wherever ``starts`` says the servos may be to ``q_to``, with the
    one set of ``speeds`` the board is sent (default ``synchronised_speeds`` from the measured
    pose), else None.

    The measured pose's own way is checked first (the pose too with ``include_start``). While
    the servos may be turning, the ways from the corners of the joint box every schedule of
    the goals leaves them in are checked (``WayStarts.reach_box``, ``box_corners``, its margin
    kept), and a refused cell of schedules is split and its halves checked, ``MAX_SPLITS``
    deep at most (docs/controller.md "From where").
    """
    first = starts.measured
    if speeds is None:
        speeds = synchronised_speeds(arm, first, q_to)
    why = path_violation(arm, region, first, q_to, include_start=include_start, speeds=speeds)
    if why is not None or not starts.turning:
        return why
    if region.single_box_bounds is None:
        return _many_box_violation(arm, region, starts, q_to, speeds)
    cells = [(starts.first_cell(), 0)]
    for _ in range(MAX_CELLS):
        if not cells:
            return None
        cell, splits = cells.pop()
        lo, hi = starts.reach_box(cell)
        why = _box_way_violation(arm, region, lo, hi, q_to, speeds)
        if why is None:
            continue
        halves = starts.split(cell) if splits < MAX_SPLITS else None
        if halves is None:
            return f"from where the servos may be: {why}"
        cells += [(halves[1], splits + 1), (halves[0], splits + 1)]
    if not cells:
        return None
    return f"from where the servos may be: not settled in {MAX_CELLS} cells"


def _many_box_violation(
    arm: ArmModel, region: WorkRegion, starts: WayStarts, q_to: Vec3, speeds: Vec3
) -> str | None:
    """For a region of several boxes or with keep-outs (not convex: no margin bounds a box of
    poses by its middle or its corners): the ways from each goal the servos may be turning to
    and from the corners of where every schedule leaves them, each a pose they may be at or
    near, none proved to cover the poses between (docs/controller.md "From where")."""
    lo, hi = starts.reach_box(starts.first_cell())
    corners, _ = box_corners(arm, lo, hi)
    for start in (*(t.goal for t in starts.turning), *corners):
        why = path_violation(arm, region, start, q_to, include_start=False, speeds=speeds)
        if why is not None:
            return f"from where the servos may be: {why}"
    return None


def _box_way_violation(
    arm: ArmModel, region: WorkRegion, lo: Vec3, hi: Vec3, q_to: Vec3, speeds: Vec3
) -> str | None:
    """``path_violation`` from every pose in the joint box ``lo`` .. ``hi``: from its middle,
    kept inside by the farthest any corner's way can be from the middle's (the servos' moves
    are 1-Lipschitz in where they begin: ``sweep_rate_m`` of half the box); that refused, from
    each corner with their margin (``box_corners``)."""
    middle = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2]))
    half = (0.5 * (hi[0] - lo[0]), 0.5 * (hi[1] - lo[1]), 0.5 * (hi[2] - lo[2]))
    near = sweep_rate_m(arm, half)
    why = path_violation(
        arm, region, middle, q_to, include_start=False, speeds=speeds, margin_m=near
    )
    if why is None:
        return None
    points, margin = box_corners(arm, lo, hi)
    for corner in points:
        why = path_violation(
            arm, region, corner, q_to, include_start=False, speeds=speeds, margin_m=margin
        )
        if why is not None:
            return why
    return None


def _leg_violation(
    arm: ArmModel,
    region: WorkRegion,
    q_from: Vec3,
    q_to: Vec3,
    max_step_m: float,
    include_start: bool,
    way_from: float,
    way_span: float,
    margin_m: float,
) -> str | None:
    """``path_violation`` along one straight leg, which is the fraction ``way_from`` ..
    ``way_from + way_span`` of the whole way's time (for the reason's "at 40 %"), each point
    kept ``margin_m`` (m) inside a single box."""
    f1, f2, f3 = q_from
    finite = math.isfinite
    d_1, d_2, d_3 = q_to[0] - f1, q_to[1] - f2, q_to[2] - f3
    sweep = sweep_rate_m(arm, (d_1, d_2, d_3))
    box = region.single_box_bounds
    if box is not None and not finite(sweep + arm.d1):
        # the margin below takes min() of differences, which skips NaN: only finite numbers
        # may take that way (an overflow merely takes the general check)
        box = None
    slack = 0.0
    if box is not None and sweep > 0.0:
        spacing = min(max_step_m, sweep)  # the farthest any point moves between checked poses
        slack = spacing * spacing * (abs(d_1) + abs(d_2) + abs(d_3)) / (4.0 * sweep)
    slack += margin_m
    steps = max(1, math.ceil(sweep / max_step_m)) if finite(sweep) else 1
    s = 0.0
    k = 0
    while True:
        points = _pose_points(arm, (f1 + s * d_1, f2 + s * d_2, f3 + s * d_3))
        if box is None:
            safe = region.pose_safe(*points)
        else:
            margin = _box_margin(box, points)
            safe = margin >= slack
        if not safe and (include_start or s > 0.0):
            why = region.pose_violation(*points)
            if why is None:
                why = f"within {slack * 1e6:.1f} um of a face, closer than the check resolves"
            return f"on the way at {way_from + s * way_span:.0%}: {why}"
        if s >= 1.0 or sweep == 0.0:
            return None
        if box is None:
            k += 1
            s = k / steps
            continue
        s = min(1.0, s + max(margin - margin_m, max_step_m) / sweep)


def _pose_points(arm: ArmModel, q: Vec3) -> tuple[Vec3, Vec3, Vec3]:
    """Joint 2, the joint-3 centre and the end-effector (m) at ``q`` (eq. 3.10, 3.14, inline)."""
    a1, d1, a2, a3 = arm.lengths_m
    t1, t2, t3 = q
    c1, s1 = math.cos(t1), math.sin(t1)
    r3 = a1 + a2 * math.cos(t2)
    z3 = d1 + a2 * math.sin(t2)
    r = r3 + a3 * math.cos(t2 + t3)
    return (
        (a1 * c1, a1 * s1, d1),
        (r3 * c1, r3 * s1, z3),
        (r * c1, r * s1, z3 + a3 * math.sin(t2 + t3)),
    )


def _box_margin(
    box: tuple[float, float, float, float, float, float], points: tuple[Vec3, Vec3, Vec3]
) -> float:
    """How far (m) inside the box the closest of the points is (< 0: outside); for one convex
    box a pose is safe exactly when this is >= 0."""
    x0, y0, z0, x1, y1, z1 = box
    (kx, ky, kz), (jx, jy, jz), (ex, ey, ez) = points
    return min(
        ex - x0, x1 - ex, ey - y0, y1 - ey, ez - z0, z1 - ez,
        jx - x0, x1 - jx, jy - y0, y1 - jy, jz - z0, z1 - jz,
        kx - x0, x1 - kx, ky - y0, y1 - ky, kz - z0, z1 - kz,
    )  # fmt: skip


PART_CLEARANCE_M = 0.001
"""How far (m) inside every face ``safe_part_of_line`` keeps the way from the measured pose while
the servos may be turning: about how far apart the corners of where they may be are at full
speed (the reading gaps), so the way from those corners passes without splitting them fine."""
REACH_TRIES = 3
"""How many parts of a refused line ``safe_part_of_line`` checks from where the servos may be."""


@functools.lru_cache(maxsize=8)
def inset_region(region: WorkRegion, by_m: float) -> WorkRegion:
    """``region.inset(by_m)``, else ``region`` itself when that leaves it empty."""
    try:
        return region.inset(by_m)
    except InvalidInputError:
        return region


def safe_part_of_line(
    arm: ArmModel, region: WorkRegion, starts: WayStarts, q_to: Vec3, halvings: int = 6
) -> Vec3 | None:
    """A pose on the line from the measured pose of ``starts`` to ``q_to`` (rad) whose way from
    wherever the servos may be (``way_violation``, synchronised speeds) is safe.

    For a goal whose way leaves the region: the farthest pose found by halving the fraction
    ``halvings`` times whose way from the measured pose passes (the pose itself excluded, as
    for a pose the arm is already in), then brought nearer by halves, ``REACH_TRIES`` times at
    most, until its way from where the servos may be passes too. None when no such part is
    found, or when it would move no joint by more than half a servo tick.
    """
    q_from = starts.measured
    lo, hi = 0.0, 1.0
    d = (q_to[0] - q_from[0], q_to[1] - q_from[1], q_to[2] - q_from[2])
    part = 0.0  # the fraction of the line found safe (0: none)
    clear = inset_region(region, PART_CLEARANCE_M) if starts.turning else region
    for _ in range(halvings):
        mid = 0.5 * (lo + hi)
        q = (q_from[0] + mid * d[0], q_from[1] + mid * d[1], q_from[2] + mid * d[2])
        if path_violation(arm, clear, q_from, q, include_start=False) is None:
            lo = part = mid
        else:
            hi = mid
    for _ in range(REACH_TRIES if part > 0.0 else 0):
        q = (q_from[0] + part * d[0], q_from[1] + part * d[1], q_from[2] + part * d[2])
        if within_half_tick(q_from, q):
            return None
        if way_violation(arm, region, starts, q, include_start=False) is None:
            return q
        part *= 0.5
    return None
