"""Interacting multiple models for a target that is still, drifting, manoeuvring or on a deck.

Each axis has the state ``x = [c, u, d, v]``: a mean ``c`` moving at ``u``, and a displacement
``d`` from it with its rate ``v``; the position is ``c + d`` (``H = [1, 0, 1, 0]``), a measured
velocity ``u + v`` (``H = [0, 1, 0, 1]``). The models differ in how they move:

- *constant velocity*: ``c, u`` at constant velocity with a white-noise acceleration, ``d, v``
  held (the track's set has one, *steady*, with a small one: a still or drifting object);
- *deck*, one per period ``T``: ``d`` a harmonic oscillation at ``w = 2 pi / T`` (a small
  boat's heave and roll/pitch) about a mean that drifts with ``u`` (the boat's drift).

In the constant-velocity models the split between mean and displacement is not observed and
need not be: the covariance keeps it, and the deck models learn it from the oscillation. The
interaction is Blom and Bar-Shalom's IMM (IEEE Trans. Autom. Control 33(8), 1988) as
``filterpy.kalman.IMMEstimator`` computes it (mixing, each model's predict and update, mode
probabilities from the likelihoods, the combined estimate); the tests check both give the same
numbers on one axis. The three axes share the mode probabilities (the object is in one mode) and
each keeps its own states. Plain floats: filterpy's numpy costs ~1 s to import and tens of
microseconds per call, and it has no variable step. Times in s, distances in m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Mat = list[list[float]]
Vec = list[float]
N = 4
"""State size per axis: ``[c, u, d, v]``."""
_RANGE = range(N)


@dataclass(frozen=True, slots=True)
class Mode:
    """One model of the set: white-noise accelerations of the mean and, for a deck, of the
    oscillation, and its period."""

    accel_var: float
    """Variance ((m/s^2)^2) of the mean's acceleration held over a step (filterpy's ``var``)."""
    period_s: float = math.inf
    """The oscillation's period (s); ``inf``: no oscillation (the displacement is held)."""
    sway_accel_var: float = 0.0
    """Variance ((m/s^2)^2) of how far the oscillation departs from a pure one."""


def transition(mode: Mode, dt: float) -> Mat:
    """``F`` of ``mode`` over ``dt`` (s) for ``[c, u, d, v]``."""
    f = [[1.0, dt, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    if not math.isinf(mode.period_s):
        w = 2.0 * math.pi / mode.period_s
        cw, sw = math.cos(w * dt), math.sin(w * dt)
        f[2][2], f[2][3], f[3][2], f[3][3] = cw, sw / w, -w * sw, cw
    return f


def _white(dt: float, var: float) -> tuple[float, float, float]:
    """filterpy's ``Q_discrete_white_noise(2, dt, var)`` as ``(Q00, Q01, Q11)``."""
    dt2 = dt * dt
    return 0.25 * dt2 * dt2 * var, 0.5 * dt2 * dt * var, dt2 * var


def process_noise(mode: Mode, dt: float) -> Mat:
    """``Q`` of ``mode`` over ``dt``: white-noise acceleration blocks on ``(c, u)`` and
    ``(d, v)``."""
    a0, a1, a2 = _white(dt, mode.accel_var)
    b0, b1, b2 = _white(dt, mode.sway_accel_var)
    return [[a0, a1, 0.0, 0.0], [a1, a2, 0.0, 0.0], [0.0, 0.0, b0, b1], [0.0, 0.0, b1, b2]]


def _predicted(f: Mat, q: Mat, x: Vec, p: Mat) -> tuple[Vec, Mat]:
    """``F x`` and ``F P F' + Q`` (written out for 4 states: a generator's ``sum`` per element
    was half of an update's time)."""
    p0, p1, p2, p3 = p
    fx = [r[0] * x[0] + r[1] * x[1] + r[2] * x[2] + r[3] * x[3] for r in f]
    fp = [[r[0] * p0[j] + r[1] * p1[j] + r[2] * p2[j] + r[3] * p3[j] for j in _RANGE] for r in f]
    fpf = [
        [a[0] * r[0] + a[1] * r[1] + a[2] * r[2] + a[3] * r[3] + qi[j] for j, r in enumerate(f)]
        for a, qi in zip(fp, q, strict=True)
    ]
    return fx, fpf


_H_POS = (1.0, 0.0, 1.0, 0.0)
_H_VEL = (0.0, 1.0, 0.0, 1.0)


def _row_quad(h: tuple[float, ...] | Vec, p: Mat) -> float:
    """``h P h'``."""
    return sum(h[i] * p[i][j] * h[j] for i in _RANGE for j in _RANGE)


def _update(
    x: Vec, p: Mat, z: float, zr: float, r_pos: float, r_vel: float
) -> tuple[Vec, Mat, float]:
    """Update ``x, P`` with a position ``z`` (and a velocity ``zr`` unless NaN), sequentially
    (``R`` is diagonal, so it equals the joint update). Returns ``x, P`` and the likelihood of
    the measurement."""
    likelihood = 1.0
    for h, value, r in ((_H_POS, z, r_pos), (_H_VEL, zr, r_vel)):
        if math.isnan(value):
            continue
        ph = [sum(p[i][k] * h[k] for k in _RANGE) for i in _RANGE]  # P H'
        s = sum(h[k] * ph[k] for k in _RANGE) + r  # S = H P H' + R
        y = value - sum(h[k] * x[k] for k in _RANGE)  # y = z - H x
        gain = [v / s for v in ph]  # K = P H' / S
        x = [x[i] + gain[i] * y for i in _RANGE]
        p = [[p[i][j] - gain[i] * ph[j] for j in _RANGE] for i in _RANGE]  # (I - K H) P
        likelihood *= math.exp(-0.5 * y * y / s) / math.sqrt(2.0 * math.pi * s)
    return x, p, likelihood


class ModeSet:
    """The IMM of ``modes`` on ``axes`` axes with shared mode probabilities (sans-I/O).

    Gating, restarts and time order are the constant-velocity filter's (``TargetTracker``): only
    the samples it accepts reach the model set.

    Parameters
    ----------
    modes : tuple of Mode
        The model set; the first is taken as the most likely at the start.
    axes : int
        Independent axes (3 for a position).
    position_var, velocity_var : float
        Measurement noise variances (m^2, (m/s)^2).
    sojourn_s : float
        Mean time (s) the object keeps a mode: over ``dt`` it changes with ``1 - exp(-dt/sojourn)``.
    split_var, split_rate_var : float
        How uncertain the split of a first fix between mean and displacement is: the squares of
        the largest deck displacement (m^2) and of its rate ((m/s)^2) expected.
    floor : float
        No mode's probability falls below this: a deck model needs a period of its own history
        to learn the phase, and one whose probability collapsed would be re-mixed from the
        constant-velocity models at every step and never learn it (0: the plain IMM).
    """

    def __init__(
        self,
        modes: tuple[Mode, ...],
        axes: int,
        position_var: float,
        velocity_var: float,
        sojourn_s: float,
        split_var: float,
        split_rate_var: float,
        floor: float = 0.0,
    ) -> None:
        self.modes = modes
        self.axes = axes
        self.r_pos = position_var
        self.r_vel = velocity_var
        self.sojourn_s = sojourn_s
        self.split_var = split_var
        self.split_rate_var = split_rate_var
        self.floor = floor
        self.mu: Vec = []
        self.x: list[list[Vec]] = []
        """Per mode, per axis: the state."""
        self.p: list[list[Mat]] = []
        self.last_nis = math.nan
        """NIS of the last update's measurement against the combined prediction, all axes."""

    @property
    def started(self) -> bool:
        return bool(self.mu)

    def initialise(self, z: Vec, zr: Vec, rate_var0: float) -> None:
        """Start from a position ``z`` per axis (and velocities ``zr``, NaN: not measured)."""
        n = len(self.modes)
        self.mu = [0.5 + 0.5 / n if i == 0 else 0.5 / n for i in range(n)]
        xs, ps = [], []
        a, b = self.split_var, self.split_rate_var
        for value, rate in zip(z, zr, strict=True):
            u, pu = (0.0, rate_var0) if math.isnan(rate) else (rate, self.r_vel)
            xs.append([value, u, 0.0, 0.0])
            # c + d known to R (u + v to the rate's), the split between them to the deck's motion
            ps.append(
                [
                    [self.r_pos + a, 0.0, -a, 0.0],
                    [0.0, pu + b, 0.0, -b],
                    [-a, 0.0, a, 0.0],
                    [0.0, -b, 0.0, b],
                ]
            )
        self.x = [[list(x) for x in xs] for _ in range(n)]
        self.p = [[[list(row) for row in p] for p in ps] for _ in range(n)]
        self.last_nis = math.nan

    def _switch(self, dt: float) -> list[Vec]:
        """The mode transition matrix over ``dt``."""
        n = len(self.modes)
        leave = 1.0 - math.exp(-abs(dt) / self.sojourn_s) if n > 1 else 0.0
        return [[1.0 - leave if i == j else leave / (n - 1) for j in range(n)] for i in range(n)]

    def update(self, dt: float, z: Vec, zr: Vec) -> None:
        """Mix, predict each model by ``dt`` (s) and update it with ``z`` (``zr``)."""
        modes, n = self.modes, len(self.modes)
        m = self._switch(dt)
        cbar = [sum(m[i][j] * self.mu[i] for i in range(n)) for j in range(n)]
        omega = [[m[i][j] * self.mu[i] / cbar[j] for j in range(n)] for i in range(n)]
        new_x: list[list[Vec]] = []
        new_p: list[list[Mat]] = []
        likelihood = [1.0] * n
        prior: list[list[tuple[Vec, Mat]]] = []
        for j, mode in enumerate(modes):
            f, q = transition(mode, dt), process_noise(mode, dt)
            xs_j, ps_j, prior_j = [], [], []
            for a in range(self.axes):
                # mixed initial condition of model j
                x0 = [sum(omega[i][j] * self.x[i][a][k] for i in range(n)) for k in _RANGE]
                p0 = [[0.0] * N for _ in _RANGE]
                for i in range(n):
                    y = [self.x[i][a][k] - x0[k] for k in _RANGE]
                    w, pi = omega[i][j], self.p[i][a]
                    for r in _RANGE:
                        for c in _RANGE:
                            p0[r][c] += w * (pi[r][c] + y[r] * y[c])
                xp, pp = _predicted(f, q, x0, p0)
                prior_j.append((xp, pp))
                xu, pu, lk = _update(xp, pp, z[a], zr[a], self.r_pos, self.r_vel)
                likelihood[j] *= lk
                xs_j.append(xu)
                ps_j.append(pu)
            new_x.append(xs_j)
            new_p.append(ps_j)
            prior.append(prior_j)
        self.last_nis = self._combined_nis(cbar, prior, z, zr)
        mu = [cbar[j] * likelihood[j] for j in range(n)]
        total = sum(mu)
        # every model finding the sample impossible (underflow) keeps the predicted odds
        mu = [v / total for v in mu] if total > 0.0 and math.isfinite(total) else cbar
        if self.floor > 0.0 and min(mu) < self.floor:
            mu = [max(v, self.floor) for v in mu]
            total = sum(mu)
            mu = [v / total for v in mu]
        self.mu = mu
        self.x, self.p = new_x, new_p

    def _combined_nis(
        self, cbar: Vec, prior: list[list[tuple[Vec, Mat]]], z: Vec, zr: Vec
    ) -> float:
        """NIS of the measurement against the combined prior, summed over axes (and rates)."""
        nis = 0.0
        for a in range(self.axes):
            for h, value, r in ((_H_POS, z[a], self.r_pos), (_H_VEL, zr[a], self.r_vel)):
                if math.isnan(value):
                    continue
                means = [sum(h[k] * prior[j][a][0][k] for k in _RANGE) for j in range(len(cbar))]
                mean = sum(w * v for w, v in zip(cbar, means, strict=True))
                s = r + sum(
                    w * (_row_quad(h, prior[j][a][1]) + (means[j] - mean) ** 2)
                    for j, w in enumerate(cbar)
                )
                nis += (value - mean) ** 2 / s
        return nis

    def predict(self, dt: float) -> tuple[Vec, Vec, Vec, Vec]:
        """Position, velocity and their variances per axis ``dt`` (s) after the last update, the
        models combined by their probabilities (the state unchanged)."""
        pos, vel, pos_var, vel_var = [], [], [], []
        rows = []
        for mode in self.modes:
            f, q = transition(mode, dt), process_noise(mode, dt)
            hp = [f[0][k] + f[2][k] for k in _RANGE]  # H_pos F
            hv = [f[1][k] + f[3][k] for k in _RANGE]  # H_vel F
            rows.append((hp, hv, _row_quad(_H_POS, q), _row_quad(_H_VEL, q)))
        for a in range(self.axes):
            ps, vs, pvs, vvs = [], [], [], []
            for j, (hp, hv, qp, qv) in enumerate(rows):
                x, p = self.x[j][a], self.p[j][a]
                ps.append(sum(hp[k] * x[k] for k in _RANGE))
                vs.append(sum(hv[k] * x[k] for k in _RANGE))
                pvs.append(_row_quad(hp, p) + qp)
                vvs.append(_row_quad(hv, p) + qv)
            mu = self.mu
            mp = sum(w * v for w, v in zip(mu, ps, strict=True))
            mv = sum(w * v for w, v in zip(mu, vs, strict=True))
            pos.append(mp)
            vel.append(mv)
            pos_var.append(
                sum(w * (e + (v - mp) ** 2) for w, e, v in zip(mu, pvs, ps, strict=True))
            )
            vel_var.append(
                sum(w * (e + (v - mv) ** 2) for w, e, v in zip(mu, vvs, vs, strict=True))
            )
        return pos, vel, pos_var, vel_var
