"""Where the object is over time: still, drifting, or on the deck of a small boat in a seaway.

The deck: a small boat that follows the sea surface (its length well under the waves'), so its
heave is the surface's elevation and its roll and pitch the surface's slopes at its centre. The
sea is a sum of ``components`` seeded waves drawn from the Pierson-Moskowitz spectrum in its
two-parameter (ITTC / Bretschneider) form, S(w) = 5/16 Hs^2 wp^4 / w^5 exp(-5/4 (wp / w)^4),
fully developed: Hs = 0.21 U^2 / g and wp = 0.877 g / U for the wind U at 19.5 m, so the peak
period follows the significant height (Hs 0.5 m: 3.5 s; 1.25 m: 5.6 s). Sea state 2 is
Hs 0.1-0.5 m, sea state 3 0.5-1.25 m (WMO sea state code). The waves come from one direction
with a +-30 deg spread; the object sits at ``lever_m`` from the boat's centre on the deck.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from payload_ctrl.vectors import Vec3

G_M_S2 = 9.80665
SEA_STATE_HS_M = {2: (0.1, 0.5), 3: (0.5, 1.25)}
"""WMO sea state code: significant wave height range (m)."""


@dataclass(frozen=True)
class Drift:
    """An object at ``start_m`` moving at a constant ``velocity_m_s`` (NED)."""

    start_m: Vec3 = (0.0, 0.0, 0.0)
    velocity_m_s: Vec3 = (0.0, 0.0, 0.0)

    def at(self, t_s: float) -> Vec3:
        """The object's position (m, NED) at ``t_s`` (s)."""
        o, v = self.start_m, self.velocity_m_s
        return (o[0] + v[0] * t_s, o[1] + v[1] * t_s, o[2] + v[2] * t_s)


def peak_frequency_rad_s(hs_m: float) -> float:
    """Pierson-Moskowitz's peak frequency (rad/s) of a fully developed sea of height ``hs_m``."""
    if not math.isfinite(hs_m) or hs_m <= 0.0:
        raise ValueError(f"significant wave height must be positive, got {hs_m}")
    wind = math.sqrt(hs_m * G_M_S2 / 0.21)
    return 0.877 * G_M_S2 / wind


def pm_spectrum(w_rad_s: float, hs_m: float) -> float:
    """Pierson-Moskowitz elevation spectrum (m^2 s / rad) at ``w_rad_s``."""
    wp = peak_frequency_rad_s(hs_m)
    return 5.0 / 16.0 * hs_m**2 * wp**4 / w_rad_s**5 * math.exp(-1.25 * (wp / w_rad_s) ** 4)


@dataclass
class Deck:
    """A small boat's deck in a seeded seaway; ``at(t)`` is the object's position on it."""

    hs_m: float = 0.5
    seed: int = 1
    centre_m: Vec3 = (0.0, 0.0, 0.0)
    lever_m: Vec3 = (0.4, 0.3, 0.0)
    """The object from the boat's centre, in the deck's frame (m: forward, right, down)."""
    heading_rad: float = 0.0
    components: int = 16
    _waves: list[tuple[float, float, float, float, float]] = field(init=False)
    """(amplitude m, frequency rad/s, wavenumber rad/m, direction rad, phase rad)."""

    def __post_init__(self) -> None:
        rng = random.Random(self.seed)
        wp = peak_frequency_rad_s(self.hs_m)
        main = rng.uniform(-math.pi, math.pi)
        lo, hi = 0.6 * wp, 2.0 * wp  # shorter waves than the boat it rides over
        dw = (hi - lo) / self.components
        self._waves = []
        for i in range(self.components):
            w = lo + (i + rng.random()) * dw
            amplitude = math.sqrt(2.0 * pm_spectrum(w, self.hs_m) * dw)
            direction = main + rng.uniform(-math.radians(30.0), math.radians(30.0))
            self._waves.append(
                (amplitude, w, w * w / G_M_S2, direction, rng.uniform(0, 2 * math.pi))
            )

    def motion(self, t_s: float) -> tuple[float, float, float]:
        """(heave m, down positive; roll rad; pitch rad) of the boat at ``t_s``."""
        heave = slope_n = slope_e = 0.0
        for a, w, k, d, phase in self._waves:
            theta = w * t_s + phase
            heave += a * math.cos(theta)
            s = a * k * math.sin(theta)  # d(elevation)/d(distance along the wave)
            slope_n += s * math.cos(d)
            slope_e += s * math.sin(d)
        c, sh = math.cos(self.heading_rad), math.sin(self.heading_rad)
        along = c * slope_n + sh * slope_e
        across = -sh * slope_n + c * slope_e
        return -heave, -math.atan(across), math.atan(along)  # right side up: roll left

    def at(self, t_s: float) -> Vec3:
        """The object's position (m, NED) at ``t_s``: the lever turned by the deck's attitude."""
        heave, roll, pitch = self.motion(t_s)
        x, y, z = self.lever_m
        cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        # body (forward, right, down) to level, roll then pitch, then the boat's heading
        fwd = cp * x + sp * sr * y + sp * cr * z
        right = cr * y - sr * z
        down = -sp * x + cp * sr * y + cp * cr * z
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        o = self.centre_m
        return (o[0] + c * fwd - s * right, o[1] + s * fwd + c * right, o[2] + down + heave)
