"""The companion searching for an object the camera has not seen near the grab waypoint, or has
lost: an Archimedean spiral out from the waypoint (from the steering's last target once the
object is lost there, ``LOST_S``), flown as a moving SET_POSITION_TARGET_LOCAL_NED (position,
velocity and the turn's acceleration) until a vision fix (then the steering takes over).
Sans-I/O.

The datum is where the mission put the object (or where it was last seen), in the vehicle's own
estimate frame: a GNSS error of metres is what hides it. The spiral's radius grows by one track
spacing a turn; flown at the speed its curvature allows (``TURN_ACCEL_M_S2``), the radius grows
at about 0.3-0.5 m/s over the first turns, so it keeps up with an object drifting away from the
datum at that speed. IAMSAR's expanding square (vol. II, "Expanding square search (SS)"), which
this replaced, stops at every corner, and its squares grow by a spacing only every four legs:
past its first ring it fell behind such an object. By a geometric Monte Carlo
(``bench/bench_search.py``: 20,000 objects 1 m per axis off the datum, drifting 0.3 m/s in any
direction, a 2 m view, 18 s), the square never saw 1.4 % of objects, the spiral 0.06 %; at
0.5 m/s, 3.5 % and 0.7 %; still objects, both none. Distances in m (NED), times in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from payload_ctrl.vectors import Vec3

SEARCH_NEAR_M = 1.0
"""How near the waypoint (m) a steered hover that has seen nothing begins to search (waiting for
the hold to close within 0.3 m began it up to 4 s late), and how far ahead of the vehicle the
spiral's point may run before it waits for it."""
COVERAGE = 4.0 / 3.0
"""The search's coverage factor (IAMSAR: sweep width over track spacing): a camera that sees the
object within its view radius R sweeps 2R, and the turns are 1.5 R apart, so that the strips
overlap by a quarter against the GNSS wander and the object's own drift between turns. Turns
R apart (coverage 2) grew the search too slowly for an object drifting at 0.3 m/s."""
LOST_S = 2.0
"""A steered hover whose last fix is this old (s) searches again, about the last target the fixes
made: a drifting object seen only in passing (the search at metres a second) leaves the camera's
view from there, and a held target would wait for it to come back."""
SEARCH_SPEED_M_S = 4.0
"""The spiral's speed along its way (m/s), under the autopilots' 5 m/s (WPNAV_SPEED,
MPC_XY_CRUISE), so that their position loops keep up with it."""
TURN_ACCEL_M_S2 = 2.5
"""The most the spiral's turn asks (m/s^2, v^2 / r): ArduPilot's path limit (WPNAV_ACCEL
250 cm/s^2; PX4's MPC_ACC_HOR is 3), the position loop's corrections on top of it. Near the
datum it flies slower than ``SEARCH_SPEED_M_S``, and there the radius grows fastest for the
most turn: at 2 m/s^2, 4 of 500 drifting objects (base 9800000) got away, at 2.5 with the
search begun half a second after the waypoint, none."""
START_SPACINGS = 1.0 / 6.0
"""The spiral's radius at the datum, in track spacings (0.5 m at 3 m): the first turn's speed is
not zero, and the datum is within half a spacing of the way."""


def track_spacing(view_radius_m: float) -> float:
    """The track spacing (m) for a camera of ``view_radius_m`` (m): its sweep over ``COVERAGE``."""
    return 2.0 * view_radius_m / COVERAGE


@dataclass
class Spiral:
    """``setpoint(now, estimate)``: where on the spiral to be now, how fast to move on and the
    turn's acceleration. The spiral's point runs along it at ``speed_m_s`` (slower where the
    turn is tight) and slows while the vehicle is more than ``lead_m`` behind it, waiting at
    twice that."""

    datum_m: Vec3
    spacing_m: float
    """The track spacing (m): under the camera's view diameter, so that the strips overlap
    (``track_spacing``)."""
    speed_m_s: float = SEARCH_SPEED_M_S
    lead_m: float = SEARCH_NEAR_M
    turned_rad: float = 0.0
    """How far round the spiral its point is (rad)."""
    _last_s: float | None = None

    def __post_init__(self) -> None:
        for name, value in (("track spacing", self.spacing_m), ("search speed", self.speed_m_s)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be positive, got {value}")

    def radius_m(self, turned_rad: float) -> float:
        """The spiral's radius (m) ``turned_rad`` (rad) round: one spacing more each turn."""
        return self.spacing_m * (START_SPACINGS + turned_rad / (2.0 * math.pi))

    def point(self, turned_rad: float) -> Vec3:
        """The spiral ``turned_rad`` (rad) round (m, NED, the datum's height): north first."""
        r, d = self.radius_m(turned_rad), self.datum_m
        return (d[0] + r * math.cos(turned_rad), d[1] + r * math.sin(turned_rad), d[2])

    def setpoint(self, now_s: float, estimate_m: Vec3) -> tuple[Vec3, Vec3, Vec3]:
        """(position m, velocity m/s, acceleration m/s^2) to fly at ``now_s`` (s) from
        ``estimate_m`` (the vehicle's estimate, m)."""
        dt = 0.0 if self._last_s is None else max(0.0, now_s - self._last_s)
        self._last_s = now_s
        here = self.point(self.turned_rad)
        behind = math.hypot(estimate_m[0] - here[0], estimate_m[1] - here[1])
        r = self.radius_m(self.turned_rad)
        speed = min(self.speed_m_s, math.sqrt(TURN_ACCEL_M_S2 * r))
        speed *= max(0.0, min(1.0, 2.0 - behind / self.lead_m))
        b = self.spacing_m / (2.0 * math.pi)  # dr / dtheta
        self.turned_rad += speed * dt / math.hypot(r, b)
        theta = self.turned_rad
        r = self.radius_m(theta)
        c, s = math.cos(theta), math.sin(theta)
        # the way's direction: d/dtheta of (r cos, r sin), made unit
        tn, te = b * c - r * s, b * s + r * c
        norm = math.hypot(tn, te)
        un, ue = tn / norm, te / norm
        # the turn's acceleration: v^2 times the curvature, square to the way and inward
        curvature = (r * r + 2.0 * b * b) / math.hypot(r, b) ** 3
        nn, ne = (ue, -un) if ue * c - un * s < 0.0 else (-ue, un)
        turn = speed * speed * curvature
        return (
            self.point(theta),
            (speed * un, speed * ue, 0.0),
            (turn * nn, turn * ne, 0.0),
        )
