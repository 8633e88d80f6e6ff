"""What a grab's timing and judgement make of capture missions flown with every grab withheld.

A grab in an intercept magnetises once the intercept has a goal on the target; the board reports
the magnet ON about ``GRAB_ON_AHEAD_S`` later, and the magnet, on, takes the object the first
moment it is within the capture radius; the arm answers the grab done at the first STATUS at
which the camera's fixes show the object keep with the magnet within that radius
(``core.contact``), MISSED when the grab's time (``GRAB_ON_TARGET_WAIT_S``) ends first. A
withheld mission's magnet is never on, so this bench judges by the track's estimate at each
STATUS instead (the rule before the fixes: it over-counts done beside on the deck). While the
arm tracks the object, the magnet command changes nothing of its motion, so a mission flown
without any grab (``capture_grab(observe=...)``) shows what a grab would have done: every 10 ms
from when the mission would first ask, the controller's own outlook
(``Controller.grab_outlook``: whether its wait would magnetise now, and its estimate of the
magnet against the object) beside the truth (the magnet's distance from the object), and the
same at each board STATUS.

Printed, per row of ``bench_capture``'s table:

- the first grab by the controller's rule, judged by the track: done with the object taken,
  done beside it (not taken), MISSED (and of those, taken all the same), never magnetised;
- the same grab judged at one look only, the first STATUS with the magnet ON (the rule before
  the magnet was held on the target), for comparison;
- the estimate's probability against the truth: how often the magnet was truly within the
  capture radius, per band of the probability it gave, at the board's STATUS reports (where a
  grab is judged; between them the measured joints age).

Seeds are ``base .. base + missions - 1`` (default base: fresh and printed).
Run: ``python bench/bench_grab_timing.py`` (two missions, as ``make bench``), ``--missions N``,
``--base B``, ``--row R``, ``--jobs J``. docs/capture-bench.md "The magnet held on the target"
has a full run.
"""

from __future__ import annotations

import random
import sys
import time
from bisect import bisect_right
from concurrent.futures import ProcessPoolExecutor
from itertools import pairwise
from pathlib import Path
from typing import NamedTuple

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_capture import ROWS

from payload_ctrl.core.grab import GRAB_CONFIDENCE
from payload_ctrl.core.tracking import GRAB_ON_AHEAD_S, GRAB_ON_TARGET_WAIT_S
from payload_ctrl.tools.args import Parser
from payload_ctrl.vectors import Vec3
from sitl_scripts.capture_scenario import CAPTURE_RADIUS_M, capture_grab, magnet_to_object_m
from sitl_scripts.closed_loop import ClosedLoop
from sitl_scripts.flight import Quadcopter

SAMPLE_S = 0.01
BANDS = (0.0, 0.1, 0.3, 0.5, 0.7, 0.85, 0.95, 0.99, 1.0)
"""The probability bands the estimate is judged in."""


class Moment(NamedTuple):
    t: float
    on_target: bool
    """The controller's wait would magnetise now."""
    probability: float
    """Its estimate that the magnet is within ``GRAB_CAPTURE_RADIUS_M`` (0 without one)."""
    truth_m: float
    """The magnet's true distance from the object (m): it holds it within
    ``CAPTURE_RADIUS_M``, the simulation's truth."""


class Mission(NamedTuple):
    moments: list[Moment]
    """Every ``SAMPLE_S`` from when the first grab would be asked."""
    reports: list[Moment]
    """At each board STATUS (the step it reached the controller in): a grab is judged at those
    that show the magnet ON; between them the measured joints age."""


def _mission(job: tuple[int, int]) -> Mission:
    seed, row = job
    mission = Mission([], [])
    last_call: list[float] = []

    def observe(sim: ClosedLoop, quad: Quadcopter, obj: Vec3) -> None:
        reported = bool(last_call) and sim.status_s > last_call[0]
        last_call[:] = [sim.now]
        sampled = not mission.moments or sim.now >= mission.moments[-1].t + SAMPLE_S
        if not (reported or sampled):
            return
        on_target, estimate = sim.core.grab_outlook(sim.now)
        truth = magnet_to_object_m(sim, quad, obj)
        p = 0.0 if estimate is None else estimate.probability
        moment = Moment(sim.now, on_target, p, truth)
        if sampled:
            mission.moments.append(moment)
        if reported:
            mission.reports.append(moment)

    capture_grab(seed, True, ROWS[row], observe=observe)
    return mission


def first_grab(mission: Mission, looks: float = GRAB_ON_TARGET_WAIT_S) -> str:
    """What the controller's rule makes of the first grab: ``grabbed``, ``beside`` (done, the
    object not taken), ``MISSED``, ``MISSED, taken`` or ``never`` (no goal on the target in
    time). The magnet comes on at the first STATUS ``GRAB_ON_AHEAD_S`` after the rule first
    holds (while the magnet can still come on within ``GRAB_ON_TARGET_WAIT_S``); the grab is
    judged at each STATUS from then until ``looks`` (s) after its request (at least that first
    one)."""
    moments, reports = mission.moments, mission.reports
    if not moments:
        return "never"
    start = moments[0].t
    end = start + GRAB_ON_TARGET_WAIT_S
    # as the runner: only while the magnet can still come on within the grab's time
    in_time = end - GRAB_ON_AHEAD_S
    magnetised = next((m.t for m in moments if m.on_target and m.t <= in_time), None)
    if magnetised is None:
        return "never"
    on = [r for r in reports if r.t >= magnetised + GRAB_ON_AHEAD_S]
    if not on:
        return "never"
    judged = [r for r in on if r.t <= max(on[0].t, start + looks)]
    done = next((r.t for r in judged if r.probability >= GRAB_CONFIDENCE), None)
    until = judged[-1].t if done is None else done
    seen = sorted((*judged, *(m for m in moments if on[0].t <= m.t <= until)), key=lambda m: m.t)
    taken = any(m.truth_m <= CAPTURE_RADIUS_M for m in seen)
    if done is None:
        return "MISSED, taken" if taken else "MISSED"
    return "grabbed" if taken else "beside"


OUTCOMES = ("grabbed", "beside", "MISSED", "MISSED, taken", "never")


def _tally(firsts: list[str]) -> str:
    n = len(firsts)
    grabbed = firsts.count("grabbed")
    rest = ", ".join(f"{firsts.count(k)} {k}" for k in OUTCOMES[1:])
    return f"{100 * grabbed / n:5.1f} % ({grabbed} of {n}; {rest})"


def report(missions: list[Mission]) -> list[str]:
    """The figures, as lines."""
    lines = [
        "first grab by the controller's rule: " + _tally([first_grab(m) for m in missions]),
        "the same judged at one look (the first STATUS with the magnet ON): "
        + _tally([first_grab(m, looks=0.0) for m in missions]),
    ]
    bands = [[0, 0] for _ in BANDS[:-1]]
    for m in (r for mission in missions for r in mission.reports):
        band = bands[min(bisect_right(BANDS, m.probability), len(bands)) - 1]
        band[0] += 1
        band[1] += m.truth_m <= CAPTURE_RADIUS_M
    radius = CAPTURE_RADIUS_M * 1e3
    lines.append(
        f"the estimate's probability against the truth (within {radius:g} mm), at the STATUS"
        " reports:"
    )
    for (lo, hi), (count, within) in zip(pairwise(BANDS), bands, strict=True):
        if count:
            lines.append(f"  {lo:4.2f}-{hi:4.2f}  {100 * within / count:5.1f} % of {count}")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="python bench/bench_grab_timing.py", description=__doc__)
    parser.add_argument("--missions", type=int, default=2, help="seeds")
    parser.add_argument("--base", type=int, default=None, help="first seed (default: random)")
    parser.add_argument("--row", type=int, default=0, help="bench_capture's row")
    parser.add_argument("--jobs", type=int, default=1, help="processes")
    args = parser.parse_args(argv)
    if not 0 <= args.row < len(ROWS):
        parser.error(f"rows are 0..{len(ROWS) - 1}")
    if args.missions < 1 or args.jobs < 1:
        parser.error("--missions and --jobs take a positive number")
    base = args.base if args.base is not None else random.SystemRandom().randrange(10**6, 10**7)
    print(f"seeds {base}..{base + args.missions - 1} (--base {base}), row {args.row}:")
    print(f"  {ROWS[args.row].label}")
    start = time.perf_counter()
    jobs = [(s, args.row) for s in range(base, base + args.missions)]
    with ProcessPoolExecutor(args.jobs) as pool:
        missions = list(pool.map(_mission, jobs, chunksize=1))
    for line in report(missions):
        print(line)
    print(f"({time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
