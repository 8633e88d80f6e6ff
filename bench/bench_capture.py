"""Capture success over seeded missions: this controller against the thesis, on the same seeds.

Each seed draws the wind (mean up to 3 m/s per axis, gusts 0.2-0.8 m/s), the heading, and the
vision source's noise (2-6 mm), dropouts (0-20 %) and latency (20-80 ms); the vehicle flies to
the grab waypoint over the object and the grab comes 1 s after arrival, as in the mission, and
is asked again after each FAILED answer (after a MISSED one the magnet is released first) while
the mission holds (20 s, the ArduPilot plan's NAV_SCRIPT_TIME; the "first grab" figure is the
PX4 plan's single DO_GRIPPER attempt) (``sitl_scripts.capture_scenario``). A grab succeeds when
the arm answers it done and the magnet was within the capture radius of the object's point as
the magnet reported ON. Prints the success rates (goal >= 99 % for this
controller), the mean time from arrival to grab, and the worst and the 99th-percentile
magnet-to-object distance at the grab.

Run: ``python -m bench.bench_capture [--missions N] [--base SEED]`` (default 200 missions on the
seeds from a fresh random base, printed, so no fixed list of seeds is what the code is tuned on;
``--base`` repeats a run).
"""

from __future__ import annotations

import math
import random
import statistics
import sys
import time

from payload_ctrl.tools.args import Parser
from sitl_scripts.capture_scenario import CaptureFigures, capture_grab


def summary(name: str, runs: list[CaptureFigures]) -> str:
    grabbed = [r for r in runs if math.isfinite(r.distance_m)]
    rate = sum(r.captured for r in runs) / len(runs)
    first = sum(r.captured and r.attempts == 1 for r in runs) / len(runs)
    if not grabbed:
        return f"{name}: success {rate * 100:5.1f} %, the magnet never came on"
    distances = sorted(r.distance_m for r in grabbed)
    p99 = distances[min(len(distances) - 1, int(0.99 * len(distances)))]
    mean_t = statistics.fmean(r.arrival_to_grab_s for r in grabbed)
    missing = len(runs) - len(grabbed)
    beside = sum(not r.captured for r in grabbed)
    missed = sum(r.missed for r in runs)
    return (
        f"{name}: success {rate * 100:5.1f} % ({first * 100:5.1f} % at the first grab),"
        f" arrival to grab {mean_t:4.2f} s mean,"
        f" magnet to object at the grab: median {statistics.median(distances) * 1e3:5.1f} mm,"
        f" p99 {p99 * 1e3:5.1f} mm, worst {distances[-1] * 1e3:5.1f} mm;"
        f" {beside} grabs answered done beside the object"
        + (f", {missed} answered MISSED (released, asked again)" if missed else "")
        + (f", {missing} never grabbed" if missing else "")
    )


def main(argv: list[str]) -> None:
    parser = Parser(description=__doc__.splitlines()[0])
    parser.add_argument("--missions", type=int, default=200, help="missions (seeds) to fly")
    parser.add_argument("--base", type=int, default=None, help="first seed (default: random)")
    args = parser.parse_args(argv[1:])
    if args.missions < 1:
        parser.error("--missions takes a count of at least 1")
    base = random.SystemRandom().randrange(10**7) if args.base is None else args.base
    seeds = range(base, base + args.missions)
    start = time.perf_counter()
    ours = [capture_grab(seed, compensate=True) for seed in seeds]
    thesis = [capture_grab(seed, compensate=False) for seed in seeds]
    print(
        f"{args.missions} seeded missions, seeds {base}..{base + args.missions - 1}"
        f" (--base {base}), capture radius 15 mm ({time.perf_counter() - start:.0f} s)"
    )
    print(summary("this controller", ours) + " (goal >= 99 %)")
    print(summary("thesis (one level-flight move)", thesis))


if __name__ == "__main__":
    main(sys.argv)
