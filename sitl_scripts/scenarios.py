"""Seeded closed-loop scenarios: holding a point in sway, and meeting a drifting target.

Each returns its figures, so tests assert on them and ``bench/bench_hold.py`` prints them.
"""

from __future__ import annotations

import math
import random
from typing import NamedTuple

from payload_ctrl.core.events import (
    ArmState,
    MoveRequest,
    Requester,
    TargetFrame,
    TargetUpdate,
)
from payload_ctrl.estimation.synthetic import Sway
from sitl_scripts.closed_loop import VEHICLE_CLOCK_OFFSET_S, ClosedLoop, Motion

Vec3 = tuple[float, float, float]
GCS = Requester(255, 190)
VISION = Requester(1, 191)


class HoldFigures(NamedTuple):
    """RMS and worst distance (m) of the magnet from the held point, after settling."""

    rms_m: float
    max_m: float


def booted(sway: Motion, seed: int = 7) -> ClosedLoop:
    """A closed loop run until the board has finished its boot park."""
    sim = ClosedLoop(sway=sway, seed=seed)
    while sim.core.arm_state is not ArmState.PARKED:
        if sim.now > 20.0:
            raise RuntimeError("the emulated board never parked")
        sim.run_until(sim.now + 0.05)
    return sim


def hold_in_sway(
    compensate: bool,
    point_level_m: Vec3 = (0.10, 0.0, 0.22),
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
    rms = math.sqrt(sum(e * e for e in errors) / len(errors))
    return HoldFigures(rms, max(errors))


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
) -> MeetFigures:
    """A vision node streams a target drifting at ``velocity_m_s`` (level frame) past the arm."""
    sway = Sway(
        roll_amp_rad=math.radians(3.0),
        pitch_amp_rad=math.radians(2.0),
        yaw_rate_rad_s=0.0,
        yaw0_rad=0.0,
    )
    sim = booted(sway)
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
