"""The vehicle attitude filter: roll, pitch, yaw and their rates from timed attitude samples.

Three constant-rate Kalman axes (see ``constant_rate``) on the vehicle's own clock: a sample's
effective time is ``time_boot_s - delay_s``. Body rates, when all three are sent, are turned into
Euler-angle rates at the sample's attitude; a lone rate (AUTOPILOT_STATE_FOR_GIMBAL_DEVICE's yaw
rate) is taken as that angle's rate. Roll and yaw live on the circle: innovations and estimates are
wrapped. Duplicates, out-of-order samples, bad values and outliers (Mahalanobis gate) are dropped
and counted; a gap or a clock jump back re-initialises the filter and says so. ``estimate_at``
predicts to the moment the arm will act without changing the filter.
Tuning: docs/attitude-filter.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from payload_ctrl.errors import InvalidInputError
from payload_ctrl.estimation.angles import (
    body_rates_to_euler_rates,
    euler_to_quaternion,
    quaternion_to_euler,
)
from payload_ctrl.estimation.constant_rate import AxisNoise, ConstantRateFilter3
from payload_ctrl.estimation.facade import FilterFacade
from payload_ctrl.estimation.gating import (
    DropReason,
    SampleVerdict,
    SequencingConfig,
    require_positive,
)
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.vectors import Vec3

__all__ = [
    "AttitudeEstimate",
    "AttitudeFilter",
    "AttitudeFilterConfig",
    "euler_to_quaternion",
    "quaternion_to_euler",
]


_isfinite = math.isfinite
_isinf = math.isinf
_ANGLE_LIMIT = 2.0 * math.pi
_PITCH_LIMIT = 0.5 * math.pi + 1e-6


@dataclass(frozen=True, slots=True, kw_only=True)
class AttitudeFilterConfig:
    """Tuning of the attitude filter (SI units), explained in docs/attitude-filter.md.

    Roll and pitch have no default here: the configuration's ``[filter]`` sets them.
    """

    roll_pitch_accel_std_rad_s2: float
    """Process noise: std of the white-noise angular acceleration of roll and pitch."""
    yaw_accel_std_rad_s2: float = 2.0
    """Process noise: std of the white-noise angular acceleration of yaw."""
    roll_pitch_std_rad: float
    """Measurement noise of roll and pitch (vibration included)."""
    yaw_std_rad: float = 0.02
    """Measurement noise of yaw."""
    rate_std_rad_s: float
    """Measurement noise of the angular rates."""
    initial_rate_std_rad_s: float = 1.0
    """Rate uncertainty at initialisation when no rate is sent."""
    max_gap_s: float = 0.5
    """A longer gap between accepted samples re-initialises the filter."""
    max_backward_jump_s: float = 1.0
    """The vehicle clock going back by more than this is a reboot: re-initialise."""
    gate_probability: float
    """Mahalanobis gate: probability that a consistent sample passes, per axis."""
    max_consecutive_outliers: int = 10
    """After this many gated samples in a row, the next re-initialises the filter."""
    manoeuvre_accel_scale: float = 5.0
    """The manoeuvre model's angular acceleration std, in multiples of the process noise's
    (5 x 4 = 20 rad/s^2 as shipped, about ArduPilot's default ATC_ACCEL_R/P_MAX of 19.2): a
    sample that fails the gate is taken when it and the one before it fit that model (0: off)."""

    def __post_init__(self) -> None:
        require_positive(
            self,
            (
                "roll_pitch_accel_std_rad_s2",
                "yaw_accel_std_rad_s2",
                "roll_pitch_std_rad",
                "yaw_std_rad",
                "rate_std_rad_s",
                "initial_rate_std_rad_s",
            ),
        )
        self.sequencing()

    def sequencing(self) -> SequencingConfig:
        """The time-order and gate rules of this configuration."""
        return SequencingConfig(
            max_gap_s=self.max_gap_s,
            max_backward_jump_s=self.max_backward_jump_s,
            gate_probability=self.gate_probability,
            max_consecutive_outliers=self.max_consecutive_outliers,
            manoeuvre_accel_scale=self.manoeuvre_accel_scale,
        )

    def axis_noise(self) -> tuple[AxisNoise, AxisNoise, AxisNoise]:
        """Per-axis noise for roll, pitch, yaw."""
        tilt = AxisNoise(
            accel_var=self.roll_pitch_accel_std_rad_s2**2,
            value_std=self.roll_pitch_std_rad,
            rate_std=self.rate_std_rad_s,
            initial_rate_std=self.initial_rate_std_rad_s,
        )
        yaw = AxisNoise(
            accel_var=self.yaw_accel_std_rad_s2**2,
            value_std=self.yaw_std_rad,
            rate_std=self.rate_std_rad_s,
            initial_rate_std=self.initial_rate_std_rad_s,
        )
        return tilt, tilt, yaw


class AttitudeEstimate(NamedTuple):
    """The filtered attitude at ``time_boot_s`` (vehicle clock, s).

    Angles in rad (roll and yaw in [-pi, pi)), Euler-angle rates in rad/s, variances in rad^2 and
    (rad/s)^2 per axis (roll, pitch, yaw). ``age_s`` is ``time_boot_s`` minus the effective time of
    the last accepted sample: how far the estimate is predicted (negative: back in time).
    """

    time_boot_s: float
    roll: float
    pitch: float
    yaw: float
    roll_rate: float
    pitch_rate: float
    yaw_rate: float
    angle_var: Vec3
    rate_var: Vec3
    age_s: float

    @property
    def tilt_rad(self) -> float:
        """Angle (rad) between the body's down axis and gravity: ``acos(cos(roll) cos(pitch))``."""
        return math.acos(max(-1.0, min(1.0, math.cos(self.roll) * math.cos(self.pitch))))


class AttitudeFilter(FilterFacade[AttitudeFilterConfig]):
    """Filter of the vehicle's attitude; feed it ``AttitudeSample`` s, ask for estimates.

    Parameters
    ----------
    config : AttitudeFilterConfig
        Tuning; the shipped one suits a multicopter streaming ATTITUDE at 50-100 Hz.

    Examples
    --------
    >>> tuning = AttitudeFilterConfig(
    ...     roll_pitch_accel_std_rad_s2=4.0,
    ...     roll_pitch_std_rad=0.015,
    ...     rate_std_rad_s=0.08,
    ...     gate_probability=0.9999,
    ... )
    >>> f = AttitudeFilter(tuning)
    >>> f.update(AttitudeSample(10.0, 0.1, -0.05, 3.1)).accepted
    True
    >>> round(f.estimate_at(10.0).roll, 3)
    0.1
    """

    __slots__ = ()

    def __init__(self, config: AttitudeFilterConfig) -> None:
        self._config = config
        self._core = ConstantRateFilter3(
            self._config.axis_noise(), (True, False, True), self._config.sequencing()
        )

    def retune(self, config: AttitudeFilterConfig) -> None:
        """Take a new tuning at once; the estimate so far is kept (nothing re-initialises)."""
        self._config = config
        self._core.retune(config.axis_noise(), config.sequencing())

    @property
    def last_sample_time_s(self) -> float | None:
        """Effective vehicle time (s) of the last accepted sample; None before the first."""
        return self._core.time_s

    def update(self, sample: AttitudeSample) -> SampleVerdict:
        """Use one attitude sample, or drop it with a reason. Cost: a few microseconds.

        Returns
        -------
        SampleVerdict
            Accepted (``reset`` names a re-initialisation) or dropped (``drop`` says why). A
            dropped sample changes nothing but its counter.
        """
        roll, pitch, yaw = sample.roll, sample.pitch, sample.yaw
        p, q, r = sample.roll_rate, sample.pitch_rate, sample.yaw_rate
        t_boot, delay = sample.time_boot_s, sample.delay_s
        # One sum is finite exactly when every term is (or a term is ~1e308: then too, refused).
        if not _isfinite(t_boot + delay + roll + pitch + yaw) or (
            _isinf(p) or _isinf(q) or _isinf(r)
        ):
            return self._core.count_drop(DropReason.NOT_FINITE)
        if (
            delay < 0.0
            or t_boot < 0.0
            or abs(roll) > _ANGLE_LIMIT
            or abs(pitch) > _PITCH_LIMIT
            or abs(yaw) > _ANGLE_LIMIT
        ):
            return self._core.count_drop(DropReason.OUT_OF_RANGE)
        if _isfinite(p + q + r):
            p, q, r = body_rates_to_euler_rates(roll, pitch, p, q, r)
        return self._core.update(t_boot - delay, roll, pitch, yaw, p, q, r)

    def estimate_at(self, time_boot_s: float) -> AttitudeEstimate | None:
        """The attitude predicted to ``time_boot_s`` (vehicle clock, s); None before any sample.

        Pure: the filter is not changed. Use ``VehicleClock.to_vehicle`` to turn a companion time
        (e.g. when the arm will act) into vehicle time.

        Raises
        ------
        InvalidInputError
            ``time_boot_s`` is not finite.
        """
        if not _isfinite(time_boot_s):
            raise InvalidInputError(f"estimate time must be finite, got {time_boot_s!r}")
        predicted = self._core.predict(time_boot_s)
        if predicted is None:
            return None
        angles, rates, angle_var, rate_var = predicted
        return AttitudeEstimate(
            time_boot_s=time_boot_s,
            roll=angles[0],
            pitch=angles[1],
            yaw=angles[2],
            roll_rate=rates[0],
            pitch_rate=rates[1],
            yaw_rate=rates[2],
            angle_var=angle_var,
            rate_var=rate_var,
            age_s=time_boot_s - self._core.time_s,  # type: ignore[operator]
        )

    def latest(self) -> AttitudeEstimate | None:
        """The estimate at the last accepted sample's time; None before any sample."""
        t = self._core.time_s
        return None if t is None else self.estimate_at(t)
