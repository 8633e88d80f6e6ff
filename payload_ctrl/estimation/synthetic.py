"""Seeded synthetic attitude streams: a swaying vehicle seen through a vibrating, faulty link.

For tests, benches, the docs' plot and demos: the truth is a smooth sway (sinusoidal roll and
pitch, a steady yaw turn that crosses +-pi); the samples add white noise, vibration, outliers,
dropouts, reordering and duplicates, each marked so a test can check what the filter did with it.
Only the standard library's ``random.Random(seed)``: the same seed gives the same stream anywhere.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, replace
from enum import Enum

from payload_ctrl.estimation.angles import euler_rates_to_body_rates, wrap_angle
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.vectors import Vec3

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class Sway:
    """The true motion: ``roll = roll_amp sin(2 pi roll_hz t)``, likewise pitch; yaw turns."""

    roll_amp_rad: float = math.radians(10.0)
    roll_hz: float = 0.5
    pitch_amp_rad: float = math.radians(5.0)
    pitch_hz: float = 0.3
    yaw0_rad: float = 2.5
    yaw_rate_rad_s: float = 0.3

    def at(self, t: float) -> tuple[Vec3, Vec3]:
        """True ``(roll, pitch, yaw)`` (rad, yaw wrapped) and their Euler rates (rad/s) at ``t``."""
        wr, wp = _TWO_PI * self.roll_hz, _TWO_PI * self.pitch_hz
        angles = (
            self.roll_amp_rad * math.sin(wr * t),
            self.pitch_amp_rad * math.sin(wp * t),
            wrap_angle(self.yaw0_rad + self.yaw_rate_rad_s * t),
        )
        rates = (
            self.roll_amp_rad * wr * math.cos(wr * t),
            self.pitch_amp_rad * wp * math.cos(wp * t),
            self.yaw_rate_rad_s,
        )
        return angles, rates


@dataclass(frozen=True, slots=True)
class LinkFaults:
    """How the samples are spoiled: noise, vibration, and what the link does to them."""

    rate_hz: float = 100.0
    angle_noise_std_rad: float = 0.005
    angle_vibration_rad: float = 0.02
    """Amplitude of the vibration seen on the angles (rad)."""
    rate_noise_std_rad_s: float = 0.03
    rate_vibration_rad_s: float = 0.1
    """Amplitude of the vibration seen on the body rates (rad/s)."""
    vibration_hz: float = 37.0
    send_rates: bool = True
    outlier_probability: float = 0.01
    outlier_rad: float = 0.5
    duplicate_probability: float = 0.01
    swap_probability: float = 0.01
    """Probability that a sample arrives before its predecessor (which is then out of order)."""
    dropouts: tuple[tuple[float, float], ...] = ((3.0, 3.25), (6.0, 6.8))
    """``(start, end)`` times (s) with no samples; a gap longer than the filter's limit restarts
    it."""


class Fault(Enum):
    """What was done to a synthetic sample."""

    NONE = "none"
    OUTLIER = "outlier"
    DUPLICATE = "duplicate"
    LATE = "late"
    """Arrives after its successor: out of order."""


@dataclass(frozen=True, slots=True)
class SyntheticSample:
    """One sample as sent, the truth at its time, and the fault it carries."""

    sample: AttitudeSample
    true_angles: Vec3
    true_rates: Vec3
    """Euler-angle rates (rad/s)."""
    fault: Fault


def attitude_stream(
    duration_s: float,
    seed: int,
    sway: Sway | None = None,
    faults: LinkFaults | None = None,
) -> list[SyntheticSample]:
    """The samples of ``duration_s`` seconds in arrival order.

    Parameters
    ----------
    duration_s : float
        Length of the stream (s of vehicle time, starting at 1 s).
    seed : int
        Seed of ``random.Random``: everything random comes from it.
    sway, faults : optional
        The motion and the spoiling; defaults as in the classes.
    """
    sway = sway if sway is not None else Sway()
    faults = faults if faults is not None else LinkFaults()
    rng = random.Random(seed)
    phase = rng.uniform(0.0, _TWO_PI)
    wv = _TWO_PI * faults.vibration_hz
    out: list[SyntheticSample] = []
    n = round(duration_s * faults.rate_hz)
    t0 = 1.0
    for i in range(n):
        t = t0 + i / faults.rate_hz
        if any(a <= t - t0 < b for a, b in faults.dropouts):
            continue
        angles, rates = sway.at(t)
        vib = math.sin(wv * t + phase)
        roll, pitch, yaw = (
            a + rng.gauss(0.0, faults.angle_noise_std_rad) + faults.angle_vibration_rad * vib * k
            for a, k in zip(angles, (1.0, 0.6, 0.3), strict=True)
        )
        fault = Fault.NONE
        if rng.random() < faults.outlier_probability:
            fault = Fault.OUTLIER
            axis = rng.randrange(3)
            spike = faults.outlier_rad * rng.choice((-1.0, 1.0))
            roll += spike if axis == 0 else 0.0
            pitch += spike if axis == 1 else 0.0
            yaw += spike if axis == 2 else 0.0
        body = euler_rates_to_body_rates(angles[0], angles[1], *rates)
        p, q, r = (
            w + rng.gauss(0.0, faults.rate_noise_std_rad_s) + faults.rate_vibration_rad_s * vib
            for w in body
        )
        if not faults.send_rates:
            p = q = r = math.nan
        sample = AttitudeSample(
            time_boot_s=round(t, 3),
            roll=roll,
            pitch=max(-0.5 * math.pi, min(0.5 * math.pi, pitch)),
            yaw=wrap_angle(yaw),
            roll_rate=p,
            pitch_rate=q,
            yaw_rate=r,
        )
        out.append(SyntheticSample(sample, angles, rates, fault))
        if fault is Fault.NONE and rng.random() < faults.duplicate_probability:
            out.append(SyntheticSample(sample, angles, rates, Fault.DUPLICATE))
        elif len(out) >= 2 and rng.random() < faults.swap_probability:
            previous = out[-2]
            if previous.fault is Fault.NONE and out[-1].fault is Fault.NONE:
                out[-2], out[-1] = out[-1], replace(previous, fault=Fault.LATE)
    return out
