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
  capture radius, per band of the probability it gave.

Seeds are ``base .. base + missions - 1`` (default base: fresh and printed).
Run: ``python bench/bench_grab_timing.py`` (two missions, as ``make bench``), ``--missions N``,
``--base B``, ``--row R``, ``--jobs J``. docs/capture-bench.md "When to grab" has a full run.
"""

from __future__ import annotations

import math
import random
import sys
import time
from bisect import bisect_left, bisect_right
from concurrent.futures import ProcessPoolExecutor
from itertools import pairwise
from pathlib import Path
from typing import NamedTuple

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_capture import ROWS

from payload_ctrl.core.grab import GRAB_CAPTURE_RADIUS_M, GRAB_CONFIDENCE
from payload_ctrl.core.tracking import GRAB_ON_AHEAD_S, GRAB_ON_TARGET_WAIT_S
from payload_ctrl.tools.args import Parser
from payload_ctrl.vectors import Vec3
from sitl_scripts.capture_scenario import _relative_level, capture_grab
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
    """Its estimate that the magnet is within the capture radius (0 without an estimate)."""
    truth_m: float
    """The magnet's true distance from the object."""

    @property
    def grabs(self) -> bool:
        """A magnet coming on now would be answered done, and hold the object."""
        return self.probability >= GRAB_CONFIDENCE and self.truth_m <= GRAB_CAPTURE_RADIUS_M


def _mission(job: tuple[int, int]) -> list[Moment]:
    seed, row = job
    moments: list[Moment] = []

    def observe(sim: ClosedLoop, quad: Quadcopter, obj: Vec3) -> None:
        if moments and sim.now < moments[-1].t + SAMPLE_S:
            return
        on_target, estimate = sim.core.grab_outlook(sim.now)
        truth = math.dist(sim.magnet_in_level_frame(), _relative_level(quad, obj))
        p = 0.0 if estimate is None else estimate.probability
        moments.append(Moment(sim.now, on_target, p, truth))

    capture_grab(seed, True, ROWS[row], observe=observe)
    return moments


def _later(moments: list[Moment], i: int) -> Moment | None:
    """The moment ``GRAB_ON_AHEAD_S`` after moment ``i`` (None past the window)."""
    j = bisect_left([m.t for m in moments], moments[i].t + GRAB_ON_AHEAD_S)
    return moments[j] if j < len(moments) else None


def first_grab(moments: list[Moment]) -> str:
    """``grabbed``, ``MISSED`` or ``never on target`` for the controller's own rule."""
    if not moments:
        return "never on target"
    end = moments[0].t + GRAB_ON_TARGET_WAIT_S
    for i, m in enumerate(moments):
        if m.t > end:
            break
        if m.on_target:
            later = _later(moments, i)
            return "grabbed" if later is not None and later.grabs else "MISSED"
    return "never on target"


def some_moment_grabs(moments: list[Moment]) -> bool:
    """Whether a grab sent at any moment of the wait would have grabbed."""
    end = moments[0].t + GRAB_ON_TARGET_WAIT_S if moments else 0.0
    for i, m in enumerate(moments):
        if m.t > end:
            break
        later = _later(moments, i)
        if later is not None and later.grabs:
            return True
    return False


def report(missions: list[list[Moment]]) -> list[str]:
    """The figures, as lines."""
    n = len(missions)
    firsts = [first_grab(m) for m in missions]
    grabbed = firsts.count("grabbed")
    lines = [
        f"first grab by the controller's rule: {100 * grabbed / n:5.1f} % ({grabbed} of {n};"
        f" {firsts.count('MISSED')} MISSED, {firsts.count('never on target')} never on target)",
        f"some moment of the wait would have grabbed: {sum(map(some_moment_grabs, missions))}"
        f" of {n}",
    ]
    on, held = 0, 0
    bands = [[0, 0] for _ in BANDS[:-1]]
    for moments in missions:
        for i, m in enumerate(moments):
            band = bands[min(bisect_right(BANDS, m.probability), len(bands)) - 1]
            band[0] += 1
            band[1] += m.truth_m <= GRAB_CAPTURE_RADIUS_M
            later = _later(moments, i) if m.on_target else None
            if later is not None:
                on += 1
                held += later.grabs
    if on:
        lines.append(
            f"a grab sent while the rule holds grabs {GRAB_ON_AHEAD_S:g} s later:"
            f" {100 * held / on:5.1f} % of {on} moments"
        )
    radius = GRAB_CAPTURE_RADIUS_M * 1e3
    lines.append(f"the estimate's probability against the truth (within {radius:g} mm):")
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
