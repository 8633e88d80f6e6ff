"""Seeded closed-loop scenarios: holding a point in sway, and meeting a drifting target.

Each returns its figures, so tests assert on them and ``bench/bench_hold.py`` prints them.
"""

from __future__ import annotations

import math
import random
from typing import NamedTuple

import numpy as np

from payload_ctrl.app.wiring import controller_settings
from payload_ctrl.config import Config, default_config
from payload_ctrl.core.events import (
    ArmState,
    MoveRequest,
    Requester,
    TargetFrame,
    TargetUpdate,
)
from payload_ctrl.estimation.synthetic import Sway
from payload_ctrl.kinematics import choose_solution, forward, gravity_in_arm
from payload_ctrl.kinematics.frames import body_to_level, level_to_arm, mat_vec
from payload_ctrl.vectors import Vec3
from sitl_scripts.closed_loop import VEHICLE_CLOCK_OFFSET_S, ClosedLoop, Motion

GCS = Requester(255, 190)
VISION = Requester(1, 191)


class HoldFigures(NamedTuple):
    """RMS and worst distance (m) of the magnet from the held point, after settling."""

    rms_m: float
    max_m: float


def booted(sway: Motion, seed: int = 7, config: Config | None = None) -> ClosedLoop:
    """A closed loop run until the board has finished its boot park; the controller configured
    by ``config`` (default: the shipped configuration)."""
    sim = ClosedLoop(controller_settings(config or default_config()), sway=sway, seed=seed)
    while sim.core.arm_state is not ArmState.PARKED:
        if sim.now > 20.0:
            raise RuntimeError("the emulated board never parked")
        sim.run_until(sim.now + 0.05)
    return sim


HOLD_POINT_LEVEL_M: Vec3 = (0.10, 0.0, 0.22)
"""The level-frame point the sway cases hold (m): ahead of the arm, magnet down."""
SWAY_CASES: tuple[tuple[float, float], ...] = (
    (10.0, 0.5),
    (10.0, 1.0),
    (15.0, 0.5),
    (15.0, 1.0),
    (20.0, 0.5),
    (20.0, 1.0),
)
"""Roll amplitude (deg) and frequency (Hz) of the envelope's cases."""


def hold_in_sway(
    compensate: bool,
    point_level_m: Vec3 = HOLD_POINT_LEVEL_M,
    roll_amp_deg: float = 10.0,
    roll_hz: float = 0.5,
    seconds: float = 10.0,
) -> HoldFigures:
    """Keep the magnet on a level-frame point while the vehicle rolls +-``roll_amp_deg``.

    ``compensate=False`` is the thesis: one move solved for level flight, then nothing.
    """
    sway = Sway(
        roll_amp_rad=math.radians(roll_amp_deg),
        roll_hz=roll_hz,
        pitch_amp_rad=0.0,
        yaw_rate_rad_s=0.0,
        yaw0_rad=0.0,
    )
    sim = booted(sway)
    frame = TargetFrame.LEVEL if compensate else TargetFrame.BODY_FRD
    sim.send(MoveRequest(1, GCS, frame, point_level_m, hold=compensate))
    sim.run_until(sim.now + 3.0)  # arrive and settle
    end = sim.now + seconds
    errors = []
    while sim.now < end:
        sim.run_until(sim.now + 0.01)
        errors.append(math.dist(sim.magnet_in_level_frame(), point_level_m))
    return HoldFigures(_rms(errors), max(errors))


def demanded_joints(
    roll_amp_deg: float, roll_hz: float, point_level_m: Vec3, step_s: float, seconds: float
) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and the joint angles (rad, shape (n, 3)) that keep the magnet exactly on the
    level point while the vehicle rolls, the choice's pose each instant (from the last)."""
    s = controller_settings(default_config())
    t = np.arange(0.0, seconds, step_s)
    q = np.empty((len(t), 3))
    last = s.arm.park_rad
    for k, tk in enumerate(t):
        roll = math.radians(roll_amp_deg) * math.sin(2.0 * math.pi * roll_hz * tk)
        target = level_to_arm(point_level_m, roll, 0.0, s.mount)
        best = choose_solution(
            s.arm, s.region, target, last, gravity_in_arm(roll, 0.0, s.mount), s.phi_tie_rad
        ).solution
        if best is None:
            raise ValueError(f"no pose holds {point_level_m} at {math.degrees(roll):.1f} deg")
        last = best.q
        q[k] = last
    return t, q


def capped_follow(demand: np.ndarray, cap_step: float, cells: int = 8) -> np.ndarray:
    """The angles (rad) nearest ``demand`` (least squared error over the whole run) that move at
    most ``cap_step`` (rad) a step: a dynamic programme over ``cap_step / cells`` cells."""
    cell = cap_step / cells
    lo = float(demand.min()) - cell
    grid = lo + cell * np.arange(int((float(demand.max()) + cell - lo) / cell) + 2)
    n, m = len(demand), len(grid)
    cost = (grid - demand[0]) ** 2
    came = np.empty((n, m), dtype=np.int64)
    idx = np.arange(m)
    for k in range(1, n):
        best = cost.copy()
        arg = idx.copy()
        for shift in range(1, cells + 1):  # from a cell at most cap_step away
            for lower, upper in ((slice(shift, None), slice(None, -shift)),
                                 (slice(None, -shift), slice(shift, None))):  # fmt: skip
                better = cost[upper] < best[lower]
                best[lower] = np.where(better, cost[upper], best[lower])
                arg[lower] = np.where(better, idx[upper], arg[lower])
        came[k] = arg
        cost = best + (grid - demand[k]) ** 2
    path = np.empty(n, dtype=np.int64)
    path[-1] = int(np.argmin(cost))
    for k in range(n - 1, 0, -1):
        path[k - 1] = came[k, path[k]]
    return grid[path]


def chase(demand: np.ndarray, cap_step: np.ndarray) -> np.ndarray:
    """Each joint turning toward its demanded angle now (rad, shape (n, 3)) at up to its cap,
    ``cap_step`` (rad) a step: an arm with no latency that knows nothing ahead."""
    held = demand.copy()
    for k in range(1, len(demand)):
        held[k] = held[k - 1] + np.clip(demand[k] - held[k - 1], -cap_step, cap_step)
    return held


class SwayBound(NamedTuple):
    """What an ideal arm holds in a sway case (m): on whole servo ticks, no latency, no error
    in the attitude, each joint at most at its cap."""

    peak_roll_rate_deg_s: float
    peak_joint_speed_rad_s: Vec3
    """The fastest each joint must turn to stay exactly on the point."""
    chase_rms_m: float
    """Each joint turning toward where the sway demands it now (the physical bound for an arm
    that, like this controller, cannot know the sway ahead)."""
    chase_max_m: float
    ahead_rms_m: float
    """Each joint as near its demanded angle as its cap allows with the whole sway known ahead
    (least squares, a dynamic programme per joint): no arm under these caps does better."""


def sway_bound(
    roll_amp_deg: float,
    roll_hz: float,
    caps_rad_s: Vec3,
    point_level_m: Vec3 = HOLD_POINT_LEVEL_M,
    step_s: float = 0.005,
    ahead: bool = True,
) -> SwayBound:
    """The hold error of an ideal arm under joint speed caps ``caps_rad_s`` (rad/s) while the
    vehicle rolls +-``roll_amp_deg`` at ``roll_hz``, measured over the middle two of four
    periods (``ahead=False`` skips the known-ahead figure: nan)."""
    s = controller_settings(default_config())
    period = 1.0 / roll_hz
    t, demand = demanded_joints(roll_amp_deg, roll_hz, point_level_m, step_s, 4.0 * period)
    speeds = np.abs(np.diff(demand, axis=0)).max(axis=0) / step_s
    caps = np.asarray(caps_rad_s) * step_s
    middle = np.flatnonzero((t >= period) & (t < 3.0 * period))

    def errors(held: np.ndarray) -> list[float]:
        out = []
        for k in middle:
            q = tuple(
                j.tick_to_angle(j.goal_tick(float(a)))
                for j, a in zip(s.arm.joints, held[k], strict=True)
            )
            roll = math.radians(roll_amp_deg) * math.sin(2.0 * math.pi * roll_hz * t[k])
            ee = mat_vec(s.mount.rotation, forward(s.arm, q).end_effector)  # type: ignore[arg-type]
            out.append(math.dist(body_to_level(ee, roll, 0.0), point_level_m))
        return out

    chased = errors(chase(demand, caps))
    ahead_rms = math.nan
    if ahead:
        best = np.column_stack([capped_follow(demand[:, i], float(caps[i])) for i in range(3)])
        ahead_rms = _rms(errors(best))
    return SwayBound(
        math.degrees(math.radians(roll_amp_deg) * 2.0 * math.pi * roll_hz),
        (float(speeds[0]), float(speeds[1]), float(speeds[2])),
        _rms(chased),
        max(chased),
        ahead_rms,
    )


def _rms(values: list[float]) -> float:
    return math.sqrt(sum(v * v for v in values) / len(values))


class MeetFigures(NamedTuple):
    """Closest approach (m) of the magnet to a drifting target, and when (s after the start)."""

    closest_m: float
    at_s: float


def meet_drifting_target(
    start_level_m: Vec3 = (0.10, -0.30, 0.24),
    velocity_m_s: Vec3 = (0.0, 0.3, 0.0),
    seconds: float = 2.5,
    vision_hz: float = 20.0,
    vision_noise_m: float = 0.003,
    vision_latency_s: float = 0.03,
    seed: int = 3,
    ready_level_m: Vec3 | None = None,
) -> MeetFigures:
    """A vision node streams a target drifting at ``velocity_m_s`` (level frame) past the arm:
    from the parking pose, or with the arm first moved to ``ready_level_m`` (level frame, m),
    magnet down, as it waits when a target is expected."""
    sway = Sway(
        roll_amp_rad=math.radians(3.0),
        pitch_amp_rad=math.radians(2.0),
        yaw_rate_rad_s=0.0,
        yaw0_rad=0.0,
    )
    sim = booted(sway)
    if ready_level_m is not None:
        sim.send(MoveRequest(1, GCS, TargetFrame.LEVEL, ready_level_m, hold=False))
        ready_by = sim.now + 5.0
        while sim.core.arm_state is not ArmState.IDLE:
            if sim.now > ready_by:
                raise RuntimeError(f"the arm never got to {ready_level_m}")
            sim.run_until(sim.now + 0.05)
    rng = random.Random(seed)
    t0 = sim.now
    next_frame = t0
    closest, closest_at = math.inf, 0.0
    while sim.now < t0 + seconds:
        t = sim.now - t0
        truth = tuple(p + v * t for p, v in zip(start_level_m, velocity_m_s, strict=True))
        if sim.now >= next_frame:
            next_frame += 1.0 / vision_hz
            seen = (
                truth[0] + rng.gauss(0.0, vision_noise_m),
                truth[1] + rng.gauss(0.0, vision_noise_m),
                truth[2] + rng.gauss(0.0, vision_noise_m),
            )
            stamp = sim.now + VEHICLE_CLOCK_OFFSET_S - vision_latency_s
            sim.send(TargetUpdate(VISION, TargetFrame.LEVEL, seen, stamp))
        sim.run_until(sim.now + 0.005)
        d = math.dist(sim.magnet_in_level_frame(), truth)
        if d < closest:
            closest, closest_at = d, t
    return MeetFigures(closest, closest_at)


READY_LEVEL_M: Vec3 = (0.10, 0.0, 0.24)
"""Where the arm waits for an expected target (level frame, m): straight ahead, magnet down."""
DRIFTS: tuple[tuple[Vec3, Vec3], ...] = (
    ((0.10, -0.30, 0.24), (0.0, 0.3, 0.0)),
    ((0.10, 0.45, 0.24), (0.0, -0.3, 0.0)),
    ((-0.25, 0.05, 0.24), (0.3, 0.0, 0.0)),
    ((0.40, 0.05, 0.24), (-0.3, 0.0, 0.0)),
    ((0.30, -0.15, 0.24), (-0.2, 0.2, 0.0)),
    ((-0.15, 0.30, 0.24), (0.2, -0.2, 0.0)),
    ((-0.15, -0.20, 0.24), (0.2, 0.2, 0.0)),
    ((0.30, 0.35, 0.24), (-0.2, -0.2, 0.0)),
)
"""Eight drift directions at about 0.3 m/s (start, velocity; level frame) whose paths cross the
arm's region, the issue's lateral and diagonal ones first."""


class MagnetDownWindow(NamedTuple):
    """When a drifting target can be met with the magnet down, from a start pose (s after the
    start): the target inside what the arm takes, and the earliest the arm gets there."""

    enters_s: float
    """First time the target is a target the arm takes (inf: never)."""
    leaves_s: float
    """Last such time."""
    earliest_arrival_s: float
    """Earliest time the arm, leaving at 0, can be at the target's point then, magnet down (the
    chosen, smallest-phi_c pose), at its speed limits: inf when never within the window."""


def magnet_down_window(
    start_level_m: Vec3,
    velocity_m_s: Vec3,
    from_q: Vec3,
    seconds: float = 2.5,
    step_s: float = 0.05,
) -> MagnetDownWindow:
    """Whether a magnet-down meeting is possible at all, from ``from_q`` (rad), level flight."""
    s = controller_settings(default_config())
    enters = leaves = earliest = math.inf
    for k in range(round(seconds / step_s) + 1):
        t = k * step_s
        point = (
            start_level_m[0] + velocity_m_s[0] * t,
            start_level_m[1] + velocity_m_s[1] * t,
            start_level_m[2] + velocity_m_s[2] * t,
        )
        best = choose_solution(s.arm, s.region, point, from_q).solution
        if best is None:
            continue
        enters = min(enters, t)
        leaves = t
        if best.travel_s <= t:
            earliest = min(earliest, t)
    return MagnetDownWindow(enters, leaves, earliest)
