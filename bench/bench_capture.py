"""Capture success as a table of conditions: this controller against the thesis, on the same seeds.

Each row is a ``CaptureCondition`` (``sitl_scripts.capture_scenario``): the autopilot (ArduPilot
or PX4 attitude shaping and position gains), the mean wind (0 / 4 / 8 m/s, its direction drawn)
with light or moderate Dryden turbulence, the position source (GPS, RTK) and whether the
companion steers the hover over the object from the vision fixes, the object (still, drifting
0.3 m/s, on a small boat's deck in sea state 2-3), the vision noise (4 / 15 mm) and latency
(30 / 120 ms), and the frame the vision node streams the object to the arm in (LOCAL_NED, made
with the autopilot's estimate; rows 12-15 LEVEL, relative to the arm base). Each seed draws the
heading, the wind's direction and gusts, the GNSS wander, the object's motion and the vision
dropouts (0-20 %). The vehicle flies to the grab waypoint (a steered hover that has not seen the
object from there searches about it) and the grab comes 3 s after arrival (``GRAB_SETTLE_S``),
as in the mission, asked again after each FAILED answer (after a MISSED one the magnet stays
on: the arm judges the next anew) while the mission holds (20 s, the ArduPilot plan's
NAV_SCRIPT_TIME; "first" is the PX4 plan's single DO_GRIPPER attempt). A grab succeeds when the
arm answers it done and the magnet, on, has taken the object (been within 15 mm of its point
while the emulated EPM was ON); "done beside" counts the grabs answered done with the object not
taken, and of those the ones whose object the camera never saw (the hover too far off: the grab
was a plain magnet command).

Per row: success, first-grab success, mean arrival-to-grab time, magnet-object distance p50/p99
at the grabs (where the magnet took the object; at the answer for a grab done beside it), done-
beside, the hover's error from the grab pose p50/p99 at the grab's time, and the attitude
filter's restarts; then the thesis (one level-flight move) on the same seeds.

Seeds are ``base .. base + missions - 1``; the base is a fresh random one unless given, and is
printed so that a run can be repeated.

Run: ``python -m bench.bench_capture`` (the short run ``make bench`` makes: two rows, two seeds),
``--full`` for the whole table, ``--missions N``, ``--base B``, ``--rows 0,3``, ``--jobs J``.
"""

from __future__ import annotations

import math
import random
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from payload_ctrl.tools.args import Parser
from sitl_scripts.capture_scenario import (
    CaptureCondition,
    CaptureFigures,
    capture_grab,
)

BASELINE = CaptureCondition()
"""ArduPilot, 4 m/s wind, moderate turbulence, GPS with the hover steered, a still object,
4 mm vision noise, 30 ms latency."""
ROWS: tuple[CaptureCondition, ...] = (
    BASELINE,
    CaptureCondition(target="drift"),
    CaptureCondition(target="deck"),
    CaptureCondition(steered=False),
    CaptureCondition(source="rtk", steered=False),
    CaptureCondition(source="rtk"),
    CaptureCondition(wind_m_s=0.0),
    CaptureCondition(turbulence="light"),
    CaptureCondition(wind_m_s=8.0),
    CaptureCondition(vision_noise_m=0.015),
    CaptureCondition(latency_s=0.12),
    CaptureCondition(autopilot="px4"),
    CaptureCondition(vision_frame="level"),
    CaptureCondition(target="drift", vision_frame="level"),
    CaptureCondition(wind_m_s=0.0, vision_frame="level"),
    CaptureCondition(target="deck", vision_frame="level"),
)
SHORT_ROWS = (0, 3)
SHORT_MISSIONS = 2


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def summary(runs: list[CaptureFigures]) -> str:
    """One row's figures."""
    n = len(runs)
    rate = sum(r.captured for r in runs) / n
    first = sum(r.captured and r.attempts == 1 for r in runs) / n
    grabbed = [r for r in runs if math.isfinite(r.distance_m)]
    hover = [r.hover_error_m for r in runs if math.isfinite(r.hover_error_m)]
    restarts = sum(r.attitude_restarts for r in runs)
    text = f"success {rate * 100:5.1f} %, first {first * 100:5.1f} %"
    if grabbed:
        d = [r.distance_m * 1e3 for r in grabbed]
        t = statistics.fmean(r.arrival_to_grab_s for r in grabbed)
        beside = sum(not r.captured for r in grabbed)
        unseen = sum(not r.captured and r.sightings == 0 for r in grabbed)
        text += (
            f", grab {t:4.1f} s, distance p50 {_percentile(d, 0.5):6.1f} p99"
            f" {_percentile(d, 0.99):6.1f} mm, done beside {beside} ({unseen} never seen)"
        )
    else:
        text += ", never grabbed"
    if hover:
        text += (
            f"; hover p50 {_percentile(hover, 0.5) * 100:5.1f} p99"
            f" {_percentile(hover, 0.99) * 100:5.1f} cm"
        )
    return text + f"; restarts {restarts}"


def _one(job: tuple[int, bool, CaptureCondition]) -> CaptureFigures:
    seed, compensate, condition = job
    return capture_grab(seed, compensate, condition)


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="python -m bench.bench_capture", description=__doc__)
    parser.add_argument("--full", action="store_true", help="every row (default: the short run)")
    parser.add_argument("--missions", type=int, default=None, help="seeds per row")
    parser.add_argument("--base", type=int, default=None, help="first seed (default: random)")
    parser.add_argument("--rows", default=None, help="row numbers, comma-separated")
    parser.add_argument("--jobs", type=int, default=1, help="processes")
    args = parser.parse_args(argv)
    if args.rows is not None:
        rows = [int(r) for r in args.rows.split(",")]
    else:
        rows = list(range(len(ROWS))) if args.full else list(SHORT_ROWS)
    if any(not 0 <= r < len(ROWS) for r in rows):
        parser.error(f"rows are 0..{len(ROWS) - 1}")
    missions = args.missions or (50 if args.full else SHORT_MISSIONS)
    if missions < 1 or args.jobs < 1:
        parser.error("--missions and --jobs take a positive number")
    base = args.base if args.base is not None else random.SystemRandom().randrange(10**6, 10**7)
    seeds = range(base, base + missions)
    print(f"seeds {base}..{base + missions - 1} (--base {base}), capture radius 15 mm")
    start = time.perf_counter()
    with ProcessPoolExecutor(args.jobs) as pool:
        for r in rows:
            condition = ROWS[r]
            jobs = [(s, c, condition) for c in (True, False) for s in seeds]
            results = list(pool.map(_one, jobs, chunksize=1))
            ours, thesis = results[:missions], results[missions:]
            print(f"[{r:2}] {condition.label}")
            print(f"     this controller: {summary(ours)}")
            print(f"     thesis:          {summary(thesis)}", flush=True)
    print(f"({time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
