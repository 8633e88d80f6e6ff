"""Tracking a drifting target with a constant-velocity filter, and where to meet it.

Three constant-velocity Kalman axes (see ``constant_rate``) on the position a vision node or a
ground station streams (``TargetUpdate``): position measured, velocity too when sent. Track in a
frame that does not sway with the vehicle (level or LOCAL_NED), on the vehicle clock. Outliers are
gated and counted like the attitude's; the innovations of the last updates say how far the
covariance can be believed (``consistency``: ``TargetPrediction.noise_scale``). ``intercept``
finds where the target will be when the arm gets there, by fixed-point iteration on the arm's
travel time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

from payload_ctrl.errors import ConfigError, InvalidInputError
from payload_ctrl.estimation.consistency import InnovationWindow
from payload_ctrl.estimation.constant_rate import AxisNoise, ConstantRateFilter3
from payload_ctrl.estimation.facade import FilterFacade
from payload_ctrl.estimation.gating import (
    DropReason,
    SampleVerdict,
    SequencingConfig,
    require_positive,
)
from payload_ctrl.estimation.imm import Mode, ModeSet
from payload_ctrl.vectors import NAN3, Vec3

_isfinite = math.isfinite
_isinf = math.isinf
_isnan = math.isnan


@dataclass(frozen=True, slots=True)
class TargetTrackConfig:
    """Tuning of the target tracker (SI units). The position noise has no default here: the
    configuration sets it (``control.target_noise_m``)."""

    position_std_m: float
    """Measurement noise of the position (m, per axis): the camera's."""
    accel_std_m_s2: float = 0.5
    """Process noise: std of the target's white-noise acceleration (a drifting object)."""
    velocity_std_m_s: float = 0.05
    """Measurement noise of the velocity, when sent."""
    initial_velocity_std_m_s: float = 1.0
    """Velocity uncertainty at initialisation when no velocity is sent."""
    max_gap_s: float = 1.0
    """A longer gap between accepted updates restarts the track."""
    max_backward_jump_s: float = 1.0
    """The clock going back by more than this restarts the track (vehicle reboot)."""
    gate_probability: float = 0.9999
    """Mahalanobis gate: probability that a consistent update passes, per axis."""
    max_consecutive_outliers: int = 5
    """After this many gated updates in a row, the next restarts the track (target moved)."""
    steady_accel_std_m_s2: float = 0.05
    """The prediction's steady model (``imm``): a still or drifting object's acceleration."""
    deck_periods_s: tuple[float, ...] = (1.6, 2.4, 3.7, 5.6)
    """The deck models' periods (s): a small boat's heave and roll/pitch in sea state 2-3 (WMO:
    significant height 0.1-1.25 m), whose Pierson-Moskowitz peak periods run from 1.6 s to
    5.6 s; a ratio of 1.5 apart, so that no sea's peak is far from a model's."""
    deck_accel_std_m_s2: float = 0.3
    """How far a deck's motion departs from a pure oscillation (m/s^2): a seaway is a spread of
    waves about its peak, not one."""
    deck_amplitude_m: float = 0.3
    """The largest deck displacement expected (m): how uncertain a first fix's phase is."""
    deck_drift_accel_std_m_s2: float = 0.05
    """How fast a deck's drift changes (m/s^2): the boat's, not the waves'."""
    mode_sojourn_s: float = 2.0
    """How long (s) the object keeps to one model, on average."""
    mode_floor: float = 0.01
    """No model's probability falls below this (``imm.ModeSet``'s ``floor``): the four decks
    together keep 4 % of a still object's prediction, which spreads it by as much."""

    def __post_init__(self) -> None:
        require_positive(
            self,
            (
                "accel_std_m_s2",
                "position_std_m",
                "velocity_std_m_s",
                "initial_velocity_std_m_s",
                "steady_accel_std_m_s2",
                "deck_accel_std_m_s2",
                "deck_amplitude_m",
                "deck_drift_accel_std_m_s2",
                "mode_sojourn_s",
            ),
        )
        if not all(math.isfinite(t) and t > 0.0 for t in self.deck_periods_s):
            raise ConfigError(f"deck_periods_s: must be positive, got {self.deck_periods_s!r}")
        self.sequencing()

    def modes(self) -> ModeSet:
        """The prediction's model set: steady, and a deck per period. No manoeuvre model: one
        that adapts at each step wins the likelihoods while a deck model still learns its phase,
        and the deck's state, mixed from it at each step, never learns it."""
        modes = (
            Mode(self.steady_accel_std_m_s2**2),
            *(
                Mode(self.deck_drift_accel_std_m_s2**2, period, self.deck_accel_std_m_s2**2)
                for period in self.deck_periods_s
            ),
        )
        return ModeSet(
            modes,
            3,
            self.position_std_m**2,
            self.velocity_std_m_s**2,
            self.mode_sojourn_s,
            self.deck_amplitude_m**2,
            # the displacement's rate at the longest period: a sea's short waves are low
            (2.0 * math.pi * self.deck_amplitude_m / max(self.deck_periods_s, default=math.inf))
            ** 2,
            self.mode_floor,
        )

    def sequencing(self) -> SequencingConfig:
        """The time-order and gate rules of this configuration."""
        return SequencingConfig(
            max_gap_s=self.max_gap_s,
            max_backward_jump_s=self.max_backward_jump_s,
            gate_probability=self.gate_probability,
            max_consecutive_outliers=self.max_consecutive_outliers,
        )

    def axis_noise(self) -> AxisNoise:
        """The noise of each of the three axes."""
        return AxisNoise(
            accel_var=self.accel_std_m_s2**2,
            value_std=self.position_std_m,
            rate_std=self.velocity_std_m_s,
            initial_rate_std=self.initial_velocity_std_m_s,
        )


class TargetPrediction(NamedTuple):
    """The tracked target at ``time_s`` (s): position (m), velocity (m/s), variances per axis."""

    time_s: float
    position: Vec3
    velocity: Vec3
    position_var: Vec3
    velocity_var: Vec3
    age_s: float
    """``time_s`` minus the time of the last accepted update."""
    noise_scale: float = 1.0
    """Multiply the variances by this for what the recent innovations bear out (an upper bound
    at 95 %; 1 with too few updates): the tuning's noise is the worst camera's, not this one's."""


class Intercept(NamedTuple):
    """Where and when to meet the target.

    ``converged`` is False when the iteration did not settle within its budget (the target outruns
    the arm) or the travel time is not finite (out of reach); ``position`` is then the last guess.
    """

    time_s: float
    """When the arm gets there (s, the tracker's clock)."""
    travel_time_s: float
    position: Vec3
    converged: bool
    iterations: int


class TargetTracker(FilterFacade[TargetTrackConfig]):
    """Constant-velocity tracker of one target in three axes.

    Parameters
    ----------
    config : TargetTrackConfig
        Tuning; its defaults suit a target drifting at up to ~1 m/s seen at 10-50 Hz.
    """

    __slots__ = ("_imm", "_imm_innovations", "_innovations")

    def __init__(self, config: TargetTrackConfig) -> None:
        self._config = config
        noise = self._config.axis_noise()
        self._core = ConstantRateFilter3(
            (noise, noise, noise), (False, False, False), self._config.sequencing()
        )
        self._innovations = InnovationWindow()
        self._imm = self._config.modes()
        self._imm_innovations = InnovationWindow()

    def reset(self) -> None:
        """Forget the state and the innovations; the next accepted update initialises it."""
        self._core.reset()
        self._innovations.clear()
        self._imm = self._config.modes()
        self._imm_innovations.clear()

    @property
    def mode_probabilities(self) -> tuple[float, ...]:
        """How likely each model of the prediction is (steady, then the decks)."""
        return tuple(self._imm.mu)

    @property
    def last_update_time_s(self) -> float | None:
        """Time (s) of the last accepted update; None before the first."""
        return self._core.time_s

    def update(self, time_s: float, position: Vec3, velocity: Vec3 = NAN3) -> SampleVerdict:
        """Use one measurement at ``time_s`` (s): ``position`` (m) and ``velocity`` (m/s).

        A velocity component is used when finite; a NaN one is treated as not sent.
        """
        x, y, z = position
        vx, vy, vz = velocity
        if not _isfinite(time_s + x + y + z) or _isinf(vx) or _isinf(vy) or _isinf(vz):
            return self._core.count_drop(DropReason.NOT_FINITE)
        if time_s < 0.0:
            return self._core.count_drop(DropReason.OUT_OF_RANGE)
        last_t = self._core.time_s
        verdict = self._core.update(time_s, x, y, z, vx, vy, vz)
        if verdict.reset is not None:
            self._innovations.clear()
            self._imm_innovations.clear()
            self._imm.initialise([x, y, z], [vx, vy, vz], self._config.initial_velocity_std_m_s**2)
        elif verdict.accepted:
            assert last_t is not None
            self._imm.update(time_s - last_t, [x, y, z], [vx, vy, vz])
            dof = 6 - (_isnan(vx) + _isnan(vy) + _isnan(vz))  # a NaN rate was not measured
            n0, n1, n2 = self._core.last_nis
            self._innovations.add(n0 + n1 + n2, dof)
            self._imm_innovations.add(self._imm.last_nis, dof)
        return verdict

    def predict(self, time_s: float) -> TargetPrediction | None:
        """The target predicted to ``time_s`` (s) without changing the track; None before any.

        Raises
        ------
        InvalidInputError
            ``time_s`` is not finite.
        """
        return self._predicted(time_s, motion=False)

    def predict_motion(self, time_s: float) -> TargetPrediction | None:
        """The target predicted to ``time_s`` (s) by the model set (``imm``: steady, and a deck
        per period), which knows a periodic motion the constant-velocity track does not; None
        before any update. About 0.15 ms a call (the constant-velocity ``predict``: a few us), so
        it is for the grab's timing and judgement, not for scanning a path.

        Raises
        ------
        InvalidInputError
            ``time_s`` is not finite.
        """
        return self._predicted(time_s, motion=True)

    def _predicted(self, time_s: float, motion: bool) -> TargetPrediction | None:
        if not _isfinite(time_s):
            raise InvalidInputError(f"prediction time must be finite, got {time_s!r}")
        last_t = self._core.time_s
        if last_t is None:
            return None
        if motion:
            p, v, pv, vv = self._imm.predict(time_s - last_t)
            position, velocity = (p[0], p[1], p[2]), (v[0], v[1], v[2])
            position_var, velocity_var = (pv[0], pv[1], pv[2]), (vv[0], vv[1], vv[2])
            scale = self._imm_innovations.scale()
        else:
            predicted = self._core.predict(time_s)
            assert predicted is not None
            position, velocity, position_var, velocity_var = predicted
            scale = self._innovations.scale()
        return TargetPrediction(
            time_s=time_s,
            position=position,
            velocity=velocity,
            position_var=position_var,
            velocity_var=velocity_var,
            age_s=time_s - last_t,
            noise_scale=scale,
        )

    def intercept(
        self,
        now_s: float,
        travel_time_s: Callable[[Vec3], float],
        max_iterations: int = 8,
        tolerance_s: float = 1e-3,
    ) -> Intercept | None:
        """Where the target will be when the arm, leaving at ``now_s``, gets there.

        Solves ``travel_time_s(p(now_s + tau)) = tau`` for the meeting delay ``tau``: the first
        step is the fixed-point one (``tau <- travel time to the predicted point``, from
        ``tau = 0``), the next ones secant steps on the residual, which converge in a few
        iterations even when the target moves at a good fraction of the arm's speed (plain
        fixed-point steps shrink the error only by that ratio each).

        Parameters
        ----------
        now_s : float
            When the arm starts (s, the tracker's clock).
        travel_time_s : callable
            The arm's travel time (s) to a point (m, the tracking frame); ``inf`` when unreachable.
        max_iterations : int
            Budget of ``travel_time_s`` calls.
        tolerance_s : float
            Converged when ``|travel_time_s(p(now_s + tau)) - tau|`` is below this (s).

        Returns
        -------
        Intercept | None
            None before the first update. Not converged: the last guess, with the reason in
            ``travel_time_s`` (not finite: out of reach) or ``iterations == max_iterations``.

        Raises
        ------
        InvalidInputError
            ``now_s`` not finite, ``max_iterations < 1`` or ``tolerance_s <= 0``.
        """
        if not _isfinite(now_s):
            raise InvalidInputError(f"intercept time must be finite, got {now_s!r}")
        if max_iterations < 1 or not tolerance_s > 0.0:
            raise InvalidInputError("intercept needs max_iterations >= 1 and tolerance_s > 0")
        if self._core.time_s is None:
            return None
        tau = 0.0
        tau_prev = residual_prev = math.nan
        for iteration in range(1, max_iterations + 1):
            position = self._position_at(now_s + tau)
            travel = travel_time_s(position)
            if not (_isfinite(travel) and travel >= 0.0):
                return Intercept(now_s + tau, travel, position, False, iteration)
            residual = travel - tau
            if abs(residual) < tolerance_s:
                return Intercept(now_s + tau, travel, position, True, iteration)
            new_tau = travel  # fixed-point step
            if residual != residual_prev and not math.isnan(residual_prev):
                secant = tau - residual * (tau - tau_prev) / (residual - residual_prev)
                if _isfinite(secant) and secant >= 0.0:
                    new_tau = secant
            tau_prev, residual_prev, tau = tau, residual, new_tau
        return Intercept(
            now_s + tau_prev, tau_prev + residual_prev, position, False, max_iterations
        )

    def _position_at(self, time_s: float) -> Vec3:
        predicted = self._core.predict(time_s)
        assert predicted is not None
        return predicted[0]
