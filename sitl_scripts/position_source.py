"""The autopilot's position estimate: the true position plus the error of its source, seeded.

Each axis's error is a first-order Gauss-Markov process (standard deviation, correlation time)
smoothed by a first-order lag of ``SMOOTHING_S``: the wander an EKF's output keeps from a GNSS
fix, which is smooth (the fix's own noise is filtered out; a controller fed it would shake the
airframe), so the error moves by centimetres a second, not jumps. The autopilot flies to its
estimate, and LOCAL_POSITION_NED carries it; a vision fix made in LOCAL_NED carries the same
error, so the object's relative position (what the arm needs) stays right whatever the source.

- ``GPS``: a single-frequency GNSS with SBAS: horizontal error of about a metre that wanders
  over a minute (u-blox M8: 2.5 m CEP).
- ``RTK``: RTK fixed (u-blox F9P: 0.01 m + 1 ppm CEP): 2 cm horizontal.

The height, this close over the object (0.23 m), comes from a downward rangefinder (ArduPilot's
surface tracking, PX4's distance sensor): 2 cm over 5 s with every source.
- ``VISION``: external vision / motion capture (VISION_POSITION_ESTIMATE): 5 mm.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from payload_ctrl.vectors import Vec3


@dataclass(frozen=True)
class SourceModel:
    """One source's error: per horizontal and vertical axis (m, s)."""

    name: str
    sigma_xy_m: float
    sigma_z_m: float
    tau_xy_s: float
    tau_z_s: float


GPS = SourceModel("gps", 1.0, 0.02, 60.0, 5.0)
RTK = SourceModel("rtk", 0.02, 0.02, 10.0, 5.0)
VISION = SourceModel("vision", 0.005, 0.005, 5.0, 5.0)
SOURCES = {m.name: m for m in (GPS, RTK, VISION)}
SMOOTHING_S = 5.0
"""The lag that smooths the Gauss-Markov wander into the estimate's error (s)."""


@dataclass
class PositionSource:
    """``estimate(true, dt)``: the estimate after ``dt`` (s) with the vehicle at ``true`` (m)."""

    model: SourceModel = RTK
    seed: int = 1
    _rng: random.Random = field(init=False)
    _raw: list[float] = field(init=False)
    _error: list[float] = field(init=False)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)
        m = self.model
        sigmas = (m.sigma_xy_m, m.sigma_xy_m, m.sigma_z_m)
        # stationary from the start: the smoothed error's variance is the source's
        self._raw = [s * self._rng.gauss(0.0, 1.0) for s in sigmas]
        self._error = list(self._raw)

    @property
    def error_m(self) -> Vec3:
        """The estimate minus the truth now (m)."""
        e = self._error
        return (e[0], e[1], e[2])

    def step(self, dt: float) -> None:
        """Advance the wander by ``dt`` (s)."""
        m, n = self.model, self._rng.gauss
        for i, (sigma, tau) in enumerate(
            ((m.sigma_xy_m, m.tau_xy_s), (m.sigma_xy_m, m.tau_xy_s), (m.sigma_z_m, m.tau_z_s))
        ):
            a = math.exp(-dt / tau)
            raw_sigma = sigma * math.sqrt((tau + SMOOTHING_S) / tau)  # the lag takes some off
            self._raw[i] = a * self._raw[i] + raw_sigma * math.sqrt(1.0 - a * a) * n(0.0, 1.0)
            self._error[i] += (1.0 - math.exp(-dt / SMOOTHING_S)) * (self._raw[i] - self._error[i])

    def estimate(self, true_m: Vec3) -> Vec3:
        """What the autopilot believes (m, NED) with the vehicle truly at ``true_m``."""
        e = self.error_m
        return (true_m[0] + e[0], true_m[1] + e[1], true_m[2] + e[2])
