"""How often a search about the datum never sees a drifting object: the spiral (``search.Spiral``,
flown by a vehicle on its point) against the expanding square it replaced (flown corner to
corner, stopping at each: 2.5 m/s^2 up to 5 m/s, turning 0.5 m short), by a geometric Monte
Carlo. The object starts off the datum by a GNSS error (1 m per axis) and drifts in any
direction; the camera sees it within 2 m of the vehicle; the search has ``--seconds``.

Run: ``python -m bench.bench_search [--objects N] [--speed 0.3] [--seconds 18] [--seed S]``.
"""

from __future__ import annotations

import math
import random
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from payload_ctrl.tools.args import Parser
from sitl_scripts.capture_scenario import CAMERA_VIEW_M as VIEW_M
from sitl_scripts.search import Spiral, track_spacing

STEP_S = 0.1
Path2 = list[tuple[float, float, float]]
"""(time s, north m, east m) along a search."""


def spiral_path(seconds: float) -> Path2:
    """The spiral's point over ``seconds``, a vehicle on it."""
    spiral = Spiral((0.0, 0.0, 0.0), track_spacing(VIEW_M))
    path: Path2 = []
    for k in range(round(seconds / STEP_S) + 1):
        here = spiral.point(spiral.turned_rad)
        spiral.setpoint(k * STEP_S, here)
        path.append((k * STEP_S, here[0], here[1]))
    return path


def square_path(seconds: float, accel: float = 2.5, top: float = 5.0) -> Path2:
    """The expanding square (legs of 1, 1, 2, 2, ... spacings, north first, turning right),
    each leg from rest to rest, turned 0.5 m short of its corner."""
    spacing = track_spacing(VIEW_M)
    path: Path2 = []
    t = north = east = 0.0
    leg = 1
    while t <= seconds:
        length = max(0.0, math.ceil(leg / 2) * spacing - 0.5)
        dn, de = ((1, 0), (0, 1), (-1, 0), (0, -1))[(leg - 1) % 4]
        rest_to_rest = (
            2.0 * math.sqrt(length / accel)
            if length < top * top / accel
            else length / top + top / accel
        )
        steps = max(1, round(rest_to_rest / STEP_S))
        for k in range(steps):
            f = 0.5 - 0.5 * math.cos(math.pi * k / steps)
            path.append((t + k * STEP_S, north + dn * length * f, east + de * length * f))
        north, east, t, leg = north + dn * length, east + de * length, t + steps * STEP_S, leg + 1
    return path


def missed(path: Path2, objects: int, speed: float, seed: int) -> float:
    """The share of ``objects`` (seeded) that never come within the view of ``path``."""
    rng = random.Random(seed)
    unseen = 0
    for _ in range(objects):
        north, east = rng.gauss(0.0, 1.0), rng.gauss(0.0, 1.0)
        heading = rng.uniform(-math.pi, math.pi)
        vn, ve = speed * math.cos(heading), speed * math.sin(heading)
        unseen += not any(
            math.hypot(north + vn * t - n, east + ve * t - e) <= VIEW_M for t, n, e in path
        )
    return unseen / objects


def main(argv: list[str] | None = None) -> int:
    parser = Parser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=4000)
    parser.add_argument("--speed", type=float, default=0.3, help="the object's drift (m/s)")
    parser.add_argument("--seconds", type=float, default=18.0)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    print(
        f"{args.objects} objects 1 m off per axis, drifting {args.speed} m/s, a {VIEW_M:g} m"
        f" view, {args.seconds:g} s"
    )
    for name, path in (
        ("expanding square", square_path(args.seconds)),
        ("spiral", spiral_path(args.seconds)),
    ):
        share = missed(path, args.objects, args.speed, args.seed)
        print(f"  {name:17} never saw {share * 100:5.2f} %")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
