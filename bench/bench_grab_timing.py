"""What the moment a grab is sent can buy: capture missions flown with every grab withheld.

The magnet comes on about a second after its command (``GRAB_ON_AHEAD_S``: the EPM's 0.75 s
cycle and the report), and a grab counts only where the magnet is then. While the arm tracks the
object, the magnet command changes nothing of its motion, so a mission flown without any grab
(``capture_grab(observe=...)``) shows what a grab sent at each of its moments would have done:
every 10 ms from when the mission would first ask, the controller's own outlook
(``Controller.grab_outlook``: whether its wait would magnetise now, and its estimate of the
magnet against the object) beside the truth (the magnet's distance from the object).

Printed, per row of ``bench_capture``'s table:

- the first grab by the controller's own rule (the first moment its 4.5 s wait would magnetise),
  judged a second later (done at ``GRAB_CONFIDENCE`` and truly within the capture radius);
- how many missions had any moment in that wait that would have grabbed (the future known);
- of all the moments the rule holds, how many grab a second later;
- the estimate's probability against the truth: how often the magnet was truly within the
  capture radius, per band of the probability it gave, at the board's STATUS reports (a grab
  is judged at the one that shows the magnet ON; between them the measured joints age). A
  grab's outcome a second later is judged at a STATUS too.

Seeds are ``base .. base + missions - 1`` (default base: fresh and printed).
Run: ``python bench/bench_grab_timing.py`` (two missions, as ``make bench``), ``--missions N``,
``--base B``, ``--row R``, ``--jobs J``. docs/capture-bench.md "When to grab" has a full run.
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

    @property
    def grabs(self) -> bool:
        """A magnet coming on now would be answered done, and hold the object."""
        return self.probability >= GRAB_CONFIDENCE and self.truth_m <= CAPTURE_RADIUS_M


class Mission(NamedTuple):
    moments: list[Moment]
    """Every ``SAMPLE_S`` from when the first grab would be asked."""
    reports: list[Moment]
    """At each board STATUS (the step it reached the controller in): a grab is judged at the
    one that shows the magnet ON; between them the measured joints age."""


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


def held_later(mission: Mission) -> list[bool | None]:
    """For each moment, whether a grab sent then holds the object: judged at the first STATUS
    ``GRAB_ON_AHEAD_S`` or more later (None past the mission's end)."""
    held: list[bool | None] = []
    reports = mission.reports
    j = 0
    for m in mission.moments:
        while j < len(reports) and reports[j].t < m.t + GRAB_ON_AHEAD_S:
            j += 1
        held.append(reports[j].grabs if j < len(reports) else None)
    return held


def _wait(moments: list[Moment]) -> int:
    """How many moments the first grab's wait (``GRAB_ON_TARGET_WAIT_S``) holds."""
    if not moments:
        return 0
    return bisect_right([m.t for m in moments], moments[0].t + GRAB_ON_TARGET_WAIT_S)


def first_grab(moments: list[Moment], held: list[bool | None]) -> str:
    """``grabbed``, ``MISSED`` or ``never on target`` for the controller's own rule."""
    for m, h in zip(moments[: _wait(moments)], held, strict=False):
        if m.on_target:
            return "grabbed" if h else "MISSED"
    return "never on target"


def report(missions: list[Mission]) -> list[str]:
    """The figures, as lines."""
    n = len(missions)
    helds = [held_later(m) for m in missions]
    firsts = [first_grab(m.moments, h) for m, h in zip(missions, helds, strict=True)]
    grabbed = firsts.count("grabbed")
    some = sum(any(h[: _wait(m.moments)]) for m, h in zip(missions, helds, strict=True))
    lines = [
        f"first grab by the controller's rule: {100 * grabbed / n:5.1f} % ({grabbed} of {n};"
        f" {firsts.count('MISSED')} MISSED, {firsts.count('never on target')} never on target)",
        f"some moment of the wait would have grabbed: {some} of {n}",
    ]
    on, taken = 0, 0
    for mission, held in zip(missions, helds, strict=True):
        for m, h in zip(mission.moments, held, strict=True):
            if m.on_target and h is not None:
                on += 1
                taken += h
    if on:
        lines.append(
            f"a grab sent while the rule holds grabs {GRAB_ON_AHEAD_S:g} s later:"
            f" {100 * taken / on:5.1f} % of {on} moments"
        )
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
