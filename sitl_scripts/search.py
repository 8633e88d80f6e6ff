"""The companion searching for an object the camera has not seen near the grab waypoint, or has
lost: an expanding square about the waypoint (about the steering's last target once the object
is lost there, ``LOST_S``), flown corner to corner as SET_POSITION_TARGET_LOCAL_NED positions
until a vision fix (then the steering takes over). Sans-I/O.

The pattern is the IAMSAR Manual's expanding square (vol. II, "Expanding square search (SS)"):
from the datum, legs of 1, 1, 2, 2, 3, 3, ... track spacings, each turned 90 deg from the last,
so the swept squares grow by a track spacing every two legs. The datum is where the mission put
the object (or where it was last seen), in the vehicle's own estimate frame: a GNSS error of
metres is what hides it, and the square sweeps that error's size within a few legs. Distances in
m (NED).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from payload_ctrl.vectors import Vec3

CORNER_PASSED_M = 1.0
"""The search turns for the next corner within this (m) of the last, well inside the camera's
view: flown to each corner within the autopilot's 0.3 m acceptance radius, the vehicle stopped
at every turn. It is also how near the waypoint a steered hover that has seen nothing begins to
search (waiting for the hold to close within 0.3 m began it up to 4 s late)."""
COVERAGE = 4.0 / 3.0
"""The search's coverage factor (IAMSAR: sweep width over track spacing): a camera that sees the
object within its view radius R sweeps 2R, and the tracks are 1.5 R apart, so that the strips
overlap by a quarter against the GNSS wander and the object's own drift between passes. Tracks
R apart (coverage 2) grew the square too slowly for an object drifting at 0.3 m/s: 2 of 100
missions never saw it."""
LOST_S = 2.0
"""A steered hover whose last fix is this old (s) searches again, about the last target the fixes
made: a drifting object seen only in passing (the search at metres a second) leaves the camera's
view from there, and a held target would wait for it to come back."""
HEADINGS = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))
"""The legs' directions in turn (north, east, south, west: a right-hand square)."""


def track_spacing(view_radius_m: float) -> float:
    """The track spacing (m) for a camera of ``view_radius_m`` (m): its sweep over ``COVERAGE``."""
    return 2.0 * view_radius_m / COVERAGE


def corner(datum_m: Vec3, spacing_m: float, legs: int) -> Vec3:
    """Where the square is after ``legs`` legs from ``datum_m`` (the datum after 0)."""
    north, east = datum_m[0], datum_m[1]
    for leg in range(1, legs + 1):
        length = math.ceil(leg / 2) * spacing_m
        dn, de = HEADINGS[(leg - 1) % 4]
        north, east = north + dn * length, east + de * length
    return (north, east, datum_m[2])


@dataclass
class ExpandingSquare:
    """``setpoint(estimate)``: the corner to fly to now; the next once within ``reached_m``."""

    datum_m: Vec3
    spacing_m: float
    """The track spacing (m): under the camera's view diameter, so that the strips overlap
    (``track_spacing``)."""
    reached_m: float = CORNER_PASSED_M
    """A corner is reached within this (m, horizontally)."""
    legs: int = 1
    """The corner flown to: after this many legs."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.spacing_m) and self.spacing_m > 0.0):
            raise ValueError(f"track spacing must be positive, got {self.spacing_m}")

    def setpoint(self, estimate_m: Vec3) -> Vec3:
        """The corner to fly to from ``estimate_m`` (the vehicle's estimate, m)."""
        target = corner(self.datum_m, self.spacing_m, self.legs)
        if math.hypot(estimate_m[0] - target[0], estimate_m[1] - target[1]) <= self.reached_m:
            self.legs += 1
            target = corner(self.datum_m, self.spacing_m, self.legs)
        return target
