"""Three independent constant-rate Kalman filters in plain floats: the shared estimation engine.

Each axis has the state ``x = [value, rate]`` (an angle and its rate, or a position and its
velocity), the transition ``F = [[1, dt], [0, 1]]`` and filterpy's discrete white-noise process
noise ``Q = Q_discrete_white_noise(2, dt, var)``: ``G = [dt^2/2, dt]``, ``Q = G G' var`` with
``var`` the variance (unit/s^2)^2 of an acceleration held constant over each step. It measures the
value (``H = [[1, 0]]``) or the value and the rate (``H = I``), with ``R`` diagonal.

The names are filterpy's (``x, P, F, Q, H, R, K, y, S``) and every line carries its formula, so the
code reads next to ``filterpy.kalman.KalmanFilter``; the tests check both give the same numbers to
1e-9. Plain floats because numpy's per-call overhead makes filterpy cost tens of microseconds per
predict + update where this costs about one per axis (bench/bench_filter.py). Variable ``dt`` (the
samples' own times) is the point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from payload_ctrl.estimation.angles import wrap_angle
from payload_ctrl.estimation.gating import (
    ACCEPTED,
    DROPPED,
    MANOEUVRE,
    RESET,
    Counters,
    DropReason,
    EstimatorCounters,
    ResetReason,
    SampleVerdict,
    SequencingConfig,
    chi2_quantile,
    classify_time,
)
from payload_ctrl.vectors import NAN3, Vec3

_isnan = math.isnan
_PI = math.pi
_TWO_PI = 2.0 * math.pi


def white_noise_q(dt: float, var: float) -> tuple[float, float, float]:
    """``Q_discrete_white_noise(2, dt, var)`` as ``(Q00, Q01, Q11)``.

    Parameters
    ----------
    dt : float
        Step (s).
    var : float
        Variance of the piecewise-constant acceleration ((unit/s^2)^2).
    """
    dt2 = dt * dt
    return 0.25 * dt2 * dt2 * var, 0.5 * dt2 * dt * var, dt2 * var


@dataclass(frozen=True, slots=True)
class AxisNoise:
    """Noise of one axis: process (acceleration) variance and measurement standard deviations."""

    accel_var: float
    """Variance of the white-noise acceleration ((unit/s^2)^2), filterpy's ``var``."""
    value_std: float
    """Measurement noise of the value (unit), ``sqrt(R[0, 0])``."""
    rate_std: float
    """Measurement noise of the rate (unit/s), ``sqrt(R[1, 1])``."""
    initial_rate_std: float
    """Rate uncertainty (unit/s) at initialisation when the rate is not measured."""


class _Axis:
    """One axis: posterior ``x, P`` at the filter's time, and a pending posterior for a sample."""

    __slots__ = (
        "gate",
        "gate1",
        "gate2",
        "m00",
        "m01",
        "m11",
        "n0",
        "n1",
        "p00",
        "p01",
        "p11",
        "r_rate",
        "r_value",
        "wrap",
        "x0",
        "x1",
    )

    def __init__(
        self, r_value: float, r_rate: float, wrap: bool, gate1: float, gate2: float
    ) -> None:
        self.r_value = r_value
        self.r_rate = r_rate
        self.wrap = wrap
        self.gate1 = gate1
        self.gate2 = gate2
        self.gate = gate1
        self.x0 = self.x1 = 0.0
        self.p00 = self.p01 = self.p11 = 0.0
        self.n0 = self.n1 = 0.0
        self.m00 = self.m01 = self.m11 = 0.0

    def initialise(self, z: float, zr: float, rate_var0: float) -> None:
        """``x = [z, zr]``, ``P = diag(R00, R11)``; an unmeasured rate: 0 with ``rate_var0``."""
        self.x0 = wrap_angle(z) if self.wrap else z
        if not _isnan(zr):
            self.x1 = zr
            self.p11 = self.r_rate
        else:
            self.x1 = 0.0
            self.p11 = rate_var0
        self.p00 = self.r_value
        self.p01 = 0.0

    def innovate(self, dt: float, q00: float, q01: float, q11: float, z: float, zr: float) -> float:
        """Predict by ``dt`` and update with ``z`` (and ``zr`` unless NaN) into the pending slots.

        Returns the normalised innovation squared ``y' S^-1 y`` and sets ``gate`` to the gate
        threshold for its degrees of freedom; nothing is committed.
        """
        # x = F x
        x0 = self.x0 + dt * self.x1
        x1 = self.x1
        # P = F P F' + Q
        fp01 = self.p01 + dt * self.p11
        p00 = self.p00 + dt * (self.p01 + fp01) + q00
        p01 = fp01 + q01
        p11 = self.p11 + q11
        # y = z - H x   (on the circle for angles)
        y0 = z - x0
        if self.wrap:
            y0 = (y0 + _PI) % _TWO_PI - _PI
        if _isnan(zr):
            self.gate = self.gate1
            # S = H P H' + R   (H = [1, 0])
            s = p00 + self.r_value
            # K = P H' S^-1
            k0 = p00 / s
            k1 = p01 / s
            # x = x + K y
            self.n0 = x0 + k0 * y0
            self.n1 = x1 + k1 * y0
            # P = (I - K H) P
            self.m00 = p00 - k0 * p00
            self.m01 = p01 - k0 * p01
            self.m11 = p11 - k1 * p01
            # NIS = y' S^-1 y
            return y0 * y0 / s
        self.gate = self.gate2
        y1 = zr - x1
        # S = H P H' + R   (H = I)
        s00 = p00 + self.r_value
        s11 = p11 + self.r_rate
        det = s00 * s11 - p01 * p01
        # SI = S^-1
        i00 = s11 / det
        i01 = -p01 / det
        i11 = s00 / det
        # K = P H' SI
        k00 = p00 * i00 + p01 * i01
        k01 = p00 * i01 + p01 * i11
        k10 = p01 * i00 + p11 * i01
        k11 = p01 * i01 + p11 * i11
        # x = x + K y
        self.n0 = x0 + k00 * y0 + k01 * y1
        self.n1 = x1 + k10 * y0 + k11 * y1
        # P = (I - K H) P
        self.m00 = p00 - (k00 * p00 + k01 * p01)
        self.m01 = p01 - (k00 * p01 + k01 * p11)
        self.m11 = p11 - (k10 * p01 + k11 * p11)
        # NIS = y' SI y
        return y0 * (i00 * y0 + i01 * y1) + y1 * (i01 * y0 + i11 * y1)

    def direction(self, dt: float, z: float, zr: float) -> int:
        """Which way (+1 / -1) a sample departs from the prediction by ``dt``: its rate's
        innovation when measured, else its value's."""
        if _isnan(zr):
            y = z - (self.x0 + dt * self.x1)
            if self.wrap:
                y = wrap_angle(y)
        else:
            y = zr - self.x1
        return 1 if y >= 0.0 else -1

    def commit(self) -> None:
        """Make the pending posterior the filter's."""
        n0 = self.n0
        self.x0 = (n0 + _PI) % _TWO_PI - _PI if self.wrap else n0  # wrap_angle, inline
        self.x1 = self.n1
        self.p00 = self.m00
        self.p01 = self.m01
        self.p11 = self.m11

    def predicted(self, dt: float, q00: float, q11: float) -> tuple[float, float, float, float]:
        """``(value, rate, P00, P11)`` predicted by ``dt`` (s, may be negative), unchanged state."""
        # x = F x
        value = self.x0 + dt * self.x1
        if self.wrap:
            value = (value + _PI) % _TWO_PI - _PI
        # P = F P F' + Q   (diagonal only)
        fp01 = self.p01 + dt * self.p11
        return value, self.x1, self.p00 + dt * (self.p01 + fp01) + q00, self.p11 + q11


class ConstantRateFilter3:
    """Three independent constant-rate axes updated together from one timed sample, gated.

    A sample is accepted or dropped as a whole: one axis outside the Mahalanobis gate drops it
    (a message is one measurement; a spike on one axis makes the others suspect).

    Parameters
    ----------
    noise : tuple of three AxisNoise
        Per-axis process and measurement noise.
    wrap : tuple of three bool
        Which axes are angles on the circle (innovations and values wrapped to [-pi, pi)).
    rules : SequencingConfig
        Time order, gap and gate rules.
    """

    __slots__ = (
        "_accel_var",
        "_axes",
        "_counters",
        "_manoeuvre_var_scale",
        "_max_gap_s",
        "_outlier_run",
        "_rate_var0",
        "_rules",
        "_t",
        "_wide_fit",
        "last_nis",
    )

    def __init__(
        self,
        noise: tuple[AxisNoise, AxisNoise, AxisNoise],
        wrap: tuple[bool, bool, bool],
        rules: SequencingConfig,
    ) -> None:
        self._axes = tuple(_Axis(0.0, 0.0, w, 0.0, 0.0) for w in wrap)
        self.retune(noise, rules)
        self._counters = Counters()
        self._t: float | None = None
        self._outlier_run = 0
        self._wide_fit: tuple[int, int, int] | None = None
        """When the last sample failed the gate but fitted the manoeuvre model: which way (+1,
        -1; 0 not gated) each axis departed from the prediction; else None."""
        self.last_nis: Vec3 = NAN3
        """Per-axis normalised innovation squared of the last gated sample (NaN after a reset)."""

    def retune(
        self, noise: tuple[AxisNoise, AxisNoise, AxisNoise], rules: SequencingConfig
    ) -> None:
        """Take new noise and sequencing rules; the state (values, rates, covariances, the last
        sample's time, counters) is kept, so the next sample is filtered with the new tuning."""
        gate1 = chi2_quantile(rules.gate_probability, 1)
        gate2 = chi2_quantile(rules.gate_probability, 2)
        for axis, n in zip(self._axes, noise, strict=True):
            axis.r_value = n.value_std * n.value_std
            axis.r_rate = n.rate_std * n.rate_std
            axis.gate1, axis.gate2 = gate1, gate2
        self._accel_var = tuple(n.accel_var for n in noise)
        self._rate_var0 = tuple(n.initial_rate_std * n.initial_rate_std for n in noise)
        self._rules = rules
        self._max_gap_s = rules.max_gap_s
        self._manoeuvre_var_scale = rules.manoeuvre_accel_scale**2

    @property
    def time_s(self) -> float | None:
        """Time (s) of the last accepted sample, None before the first."""
        return self._t

    def counters(self) -> EstimatorCounters:
        """A snapshot of the per-reason counts."""
        return self._counters.snapshot()

    def count_drop(self, reason: DropReason) -> SampleVerdict:
        """Count a sample refused before it reached the filter (bad values) and say so."""
        self._counters.drops[reason] += 1
        return DROPPED[reason]

    def reset(self) -> None:
        """Forget the state: the next sample initialises the filter (counters are kept)."""
        self._t = None
        self._outlier_run = 0
        self._wide_fit = None

    def update(
        self, t: float, z0: float, z1: float, z2: float, zr0: float, zr1: float, zr2: float
    ) -> SampleVerdict:
        """Use one sample taken at ``t`` (s): values ``z*`` and rates ``zr*`` (NaN: not measured).

        The caller has checked that ``t`` and the values are finite and the rates finite or NaN.
        """
        last_t = self._t
        dt = math.nan if last_t is None else t - last_t
        # The common case inline (0 < dt <= max_gap_s); classify_time decides all others.
        kind = None if 0.0 < dt <= self._max_gap_s else classify_time(t, last_t, self._rules)
        if kind is None:
            ax0, ax1, ax2 = self._axes
            var0, var1, var2 = self._accel_var
            # Q = Q_discrete_white_noise(2, dt, var)
            g00, g01, g11 = white_noise_q(dt, 1.0)
            nis0 = ax0.innovate(dt, g00 * var0, g01 * var0, g11 * var0, z0, zr0)
            nis1 = ax1.innovate(dt, g00 * var1, g01 * var1, g11 * var1, z1, zr1)
            nis2 = ax2.innovate(dt, g00 * var2, g01 * var2, g11 * var2, z2, zr2)
            self.last_nis = (nis0, nis1, nis2)
            if nis0 <= ax0.gate and nis1 <= ax1.gate and nis2 <= ax2.gate:
                ax0.commit()
                ax1.commit()
                ax2.commit()
                self._t = t
                self._outlier_run = 0
                self._wide_fit = None
                self._counters.accepted += 1
                return ACCEPTED
            if _isnan(nis0) or _isnan(nis1) or _isnan(nis2):
                # Only reachable with a non-finite input the caller should have refused.
                return self.count_drop(DropReason.NOT_FINITE)
            wide = self._manoeuvre_var_scale
            if wide > 0.0:
                # the manoeuvre model: Q with the acceleration std times manoeuvre_accel_scale
                w0, w1, w2 = var0 * wide, var1 * wide, var2 * wide
                fits = (
                    ax0.innovate(dt, g00 * w0, g01 * w0, g11 * w0, z0, zr0) <= ax0.gate
                    and ax1.innovate(dt, g00 * w1, g01 * w1, g11 * w1, z1, zr1) <= ax1.gate
                    and ax2.innovate(dt, g00 * w2, g01 * w2, g11 * w2, z2, zr2) <= ax2.gate
                )
                # which way each gated axis departs from the prediction: a manoeuvre keeps its
                # direction from one sample to the next, two unlike glitches do not
                way = (
                    ax0.direction(dt, z0, zr0) if nis0 > ax0.gate else 0,
                    ax1.direction(dt, z1, zr1) if nis1 > ax1.gate else 0,
                    ax2.direction(dt, z2, zr2) if nis2 > ax2.gate else 0,
                )
                before = self._wide_fit
                agree = before is not None and all(
                    w in (0, b) for w, b in zip(way, before, strict=True)
                )
                if fits and agree:  # two in a row, the same way: a manoeuvre, not a glitch
                    self._wide_fit = way
                    ax0.commit()
                    ax1.commit()
                    ax2.commit()
                    self._t = t
                    self._outlier_run = 0
                    self._counters.accepted += 1
                    self._counters.manoeuvres += 1
                    return MANOEUVRE
                self._wide_fit = way if fits else None
            self._outlier_run += 1
            if self._outlier_run <= self._rules.max_consecutive_outliers:
                return self.count_drop(DropReason.OUTLIER)
            kind = ResetReason.OUTLIER_RUN
        if isinstance(kind, DropReason):
            return self.count_drop(kind)
        r0, r1, r2 = self._rate_var0
        self._axes[0].initialise(z0, zr0, r0)
        self._axes[1].initialise(z1, zr1, r1)
        self._axes[2].initialise(z2, zr2, r2)
        self._t = t
        self._outlier_run = 0
        self._wide_fit = None
        self.last_nis = NAN3
        self._counters.accepted += 1
        self._counters.resets[kind] += 1
        return RESET[kind]

    def state(self) -> tuple[Vec3, Vec3, tuple[Vec3, Vec3, Vec3]]:
        """The posterior at ``time_s``: values, rates, and per axis ``(P00, P01, P11)``."""
        a0, a1, a2 = self._axes
        return (
            (a0.x0, a1.x0, a2.x0),
            (a0.x1, a1.x1, a2.x1),
            ((a0.p00, a0.p01, a0.p11), (a1.p00, a1.p01, a1.p11), (a2.p00, a2.p01, a2.p11)),
        )

    def predict(self, t: float) -> tuple[Vec3, Vec3, Vec3, Vec3] | None:
        """Values, rates and their variances predicted to ``t`` (s); None before the first sample.

        The state is not changed. Before ``time_s`` the values are extrapolated back along the
        rates (``F`` with a negative ``dt``), the variances still grown by ``Q``.
        """
        if self._t is None:
            return None
        dt = t - self._t
        # Q = Q_discrete_white_noise(2, dt, var)   (diagonal only)
        g00, _, g11 = white_noise_q(dt, 1.0)
        var0, var1, var2 = self._accel_var
        ax0, ax1, ax2 = self._axes
        v0, r0, pv0, pr0 = ax0.predicted(dt, g00 * var0, g11 * var0)
        v1, r1, pv1, pr1 = ax1.predicted(dt, g00 * var1, g11 * var1)
        v2, r2, pv2, pr2 = ax2.predicted(dt, g00 * var2, g11 * var2)
        return (v0, v1, v2), (r0, r1, r2), (pv0, pv1, pv2), (pr0, pr1, pr2)
