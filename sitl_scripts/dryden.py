"""Dryden turbulence at low altitude (MIL-F-8785C, section 3.7.2; MIL-HDBK-1797, appendix A),
seeded and in simulated time.

Low altitude (below 1000 ft), with h in feet and W20 the wind speed at 20 ft:

- intensities: sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h) ** 0.4;
- scale lengths: L_u = L_v = h / (0.177 + 0.000823 h) ** 1.2, L_w = h (the model holds from
  h = 10 ft: lower, 10 ft is used);
- spectra (spatial frequency Omega, rad/m): Phi_u = sigma_u^2 (2 L_u / pi) / (1 + (L_u Omega)^2),
  Phi_v = sigma_v^2 (L_v / pi) (1 + 3 (L_v Omega)^2) / (1 + (L_v Omega)^2)^2, Phi_w likewise.

Frozen in the air moving past the vehicle at V (Taylor), each spectrum is a filter on white
noise with time constant T = L / V: u is first order, sigma_u sqrt(2 L_u / (pi V)) / (1 + T s),
so its autocorrelation is sigma_u^2 exp(-tau / T); v and w are sigma sqrt(L / (pi V))
(1 + sqrt(3) T s) / (1 + T s)^2, autocorrelation sigma^2 exp(-tau / T) (1 - tau / (2 T)). Both are
stepped by their exact discretisation (the transition matrix and the noise covariance over one
step in closed form), so any step keeps the variance and the correlation of the formulas.
u lies along the mean wind, v across it, w down.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

FT_M = 0.3048
LOW_ALTITUDE_MIN_FT = 10.0
"""MIL-F-8785C's low-altitude model holds from 10 ft."""
SQRT3 = math.sqrt(3.0)


def _height_ft(altitude_m: float) -> float:
    if not math.isfinite(altitude_m) or altitude_m < 0.0:
        raise ValueError(f"altitude must be a finite height above ground, got {altitude_m}")
    return max(LOW_ALTITUDE_MIN_FT, altitude_m / FT_M)


def intensities(altitude_m: float, w20_m_s: float) -> tuple[float, float, float]:
    """(sigma_u, sigma_v, sigma_w) (m/s) at ``altitude_m`` for the wind ``w20_m_s`` at 20 ft."""
    if not math.isfinite(w20_m_s) or w20_m_s < 0.0:
        raise ValueError(f"W20 must be a finite speed, got {w20_m_s}")
    h = _height_ft(altitude_m)
    sigma_w = 0.1 * w20_m_s
    sigma_uv = sigma_w / (0.177 + 0.000823 * h) ** 0.4
    return sigma_uv, sigma_uv, sigma_w


def scale_lengths(altitude_m: float) -> tuple[float, float, float]:
    """(L_u, L_v, L_w) (m) at ``altitude_m``."""
    h = _height_ft(altitude_m)
    l_uv = h / (0.177 + 0.000823 * h) ** 1.2
    return l_uv * FT_M, l_uv * FT_M, h * FT_M


@dataclass
class FirstOrderGust:
    """The u component: exp(-tau/T) correlated, variance sigma^2, exactly at any step."""

    sigma_m_s: float
    time_constant_s: float
    rng: random.Random
    value: float = field(init=False)

    def __post_init__(self) -> None:
        self.value = self.sigma_m_s * self.rng.gauss(0.0, 1.0)

    def step(self, dt: float) -> float:
        a = math.exp(-dt / self.time_constant_s)
        self.value = a * self.value + self.sigma_m_s * math.sqrt(1.0 - a * a) * self.rng.gauss(
            0.0, 1.0
        )
        return self.value


@dataclass
class SecondOrderGust:
    """The v and w components: (1 + sqrt(3) T s) / (1 + T s)^2 on white noise.

    The state (y1, y2): T y1' = -y1 + n, T y2' = -y2 + y1, with the noise scaled so that y1's
    variance is 1/2 (then y2's is 1/4, their covariance 1/4); the output
    sigma (sqrt(3) y1 + (1 - sqrt(3)) y2) has variance sigma^2.
    """

    sigma_m_s: float
    time_constant_s: float
    rng: random.Random
    y1: float = field(init=False)
    y2: float = field(init=False)

    def __post_init__(self) -> None:
        a, b = self._cholesky(0.5, 0.25, 0.25)  # the stationary covariance
        n1, n2 = self.rng.gauss(0.0, 1.0), self.rng.gauss(0.0, 1.0)
        self.y1, self.y2 = a[0] * n1, b[0] * n1 + b[1] * n2

    @staticmethod
    def _cholesky(p11: float, p12: float, p22: float) -> tuple[tuple[float], tuple[float, float]]:
        l11 = math.sqrt(p11)
        l21 = p12 / l11
        return (l11,), (l21, math.sqrt(max(0.0, p22 - l21 * l21)))

    @property
    def value(self) -> float:
        return self.sigma_m_s * (SQRT3 * self.y1 + (1.0 - SQRT3) * self.y2)

    def step(self, dt: float) -> float:
        h = dt / self.time_constant_s
        e = math.exp(-h)
        e2 = e * e
        # transition exp(A dt) = e^-h [[1, 0], [h, 1]]; noise covariance over the step:
        # integral_0^h e^-2u [[1, u], [u, u^2]] du (the y1 noise intensity is 1/T here)
        q11 = (1.0 - e2) / 2.0
        q12 = 0.25 - e2 * (2.0 * h + 1.0) / 4.0
        q22 = 0.25 - e2 * (2.0 * h * h + 2.0 * h + 1.0) / 4.0
        y1, y2 = e * self.y1, e * (h * self.y1 + self.y2)
        a, b = self._cholesky(q11, q12, q22)
        n1, n2 = self.rng.gauss(0.0, 1.0), self.rng.gauss(0.0, 1.0)
        self.y1, self.y2 = y1 + a[0] * n1, y2 + b[0] * n1 + b[1] * n2
        return self.value


@dataclass
class DrydenGusts:
    """Gusts (m/s) along the mean wind (u), across it (v) and down (w) at ``altitude_m``.

    ``sigma_uv_m_s`` sets the horizontal intensity; the vertical follows the handbook's ratio at
    that altitude. ``airspeed_m_s`` carries the frozen field past the vehicle (a hover in wind:
    the wind's speed; not below ``min_airspeed_m_s``, so that calm air still has a time scale).
    """

    sigma_uv_m_s: float
    altitude_m: float = 5.0
    airspeed_m_s: float = 0.0
    seed: int = 1
    min_airspeed_m_s: float = 1.0
    u: FirstOrderGust = field(init=False)
    v: SecondOrderGust = field(init=False)
    w: SecondOrderGust = field(init=False)

    def __post_init__(self) -> None:
        if not math.isfinite(self.sigma_uv_m_s) or self.sigma_uv_m_s < 0.0:
            raise ValueError(f"gust intensity must be a finite speed, got {self.sigma_uv_m_s}")
        su, _, sw = intensities(self.altitude_m, 1.0)
        speed = max(self.min_airspeed_m_s, self.airspeed_m_s)
        lu, lv, lw = scale_lengths(self.altitude_m)
        rng = random.Random(self.seed)
        s = self.sigma_uv_m_s
        self.u = FirstOrderGust(s, lu / speed, rng)
        self.v = SecondOrderGust(s, lv / speed, rng)
        self.w = SecondOrderGust(s * sw / su, lw / speed, rng)

    def step(self, dt: float) -> tuple[float, float, float]:
        """Advance by ``dt`` (s); (u, v, w) (m/s)."""
        return self.u.step(dt), self.v.step(dt), self.w.step(dt)
