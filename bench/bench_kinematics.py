"""Kinematics speed: solve + choose for one target next to the bare plain-float IK, batch IK,
and the path check of a hold's step, a long move and a slide along a face.

Prints medians of repeated timings; the floor (bare IK) is measured in the same run, so the ratio
means something on a noisy machine. Goals: solve + choose <= 3x bare IK; batch >= 2e6 points/s;
the path check of a hold's step (what each re-solve pays) <= 10x bare IK.
"""

from __future__ import annotations

import functools
import statistics
import timeit
from collections.abc import Callable

import numpy as np

from payload_ctrl.kinematics import (
    choose_solution,
    default_arm,
    default_region,
    feasible_batch,
    inverse,
    inverse_batch,
)
from payload_ctrl.kinematics.path import path_violation

REPEATS = 15


def median_us(stmt: Callable[[], object], number: int) -> float:
    """Median over REPEATS of the per-call time (us) of ``stmt``."""
    times = timeit.repeat(stmt, number=number, repeat=REPEATS)
    return statistics.median(times) / number * 1e6


def main() -> None:
    arm, region = default_arm(), default_region()
    targets = [(0.002, 0.0, 0.30), (0.10, 0.05, 0.20), (0.05, -0.08, 0.25), (0.12, 0.0, 0.15)]
    n = 2000
    for t in targets:
        # Alternate the two so that both see the same machine (load drifts on a shared box).
        bare_runs, full_runs = [], []
        for _ in range(REPEATS):
            bare_runs.append(timeit.timeit(functools.partial(inverse, arm, *t), number=n) / n)
            full_runs.append(
                timeit.timeit(functools.partial(choose_solution, arm, region, t), number=n) / n
            )
        bare = statistics.median(bare_runs) * 1e6
        full = statistics.median(full_runs) * 1e6
        print(
            f"target {t}: bare IK {bare:6.2f} us, solve+choose {full:6.2f} us,"
            f" ratio {full / bare:4.2f} (goal <= 3)"
        )
    deg = np.radians
    ways = {
        "a hold's step (20 ms at full speed)": ((0.1, 1.2, 0.3), (0.12, 1.23, 0.33)),
        "a long move from park": (arm.park_rad, (0.4, float(deg(60)), float(deg(20)))),
        "a slide along the x face": (
            (0.0, float(deg(40)), float(deg(-70))),
            (0.25, float(deg(45)), float(deg(-75))),
        ),
    }
    floor = median_us(functools.partial(inverse, arm, *targets[1]), n)
    for name, (a, b) in ways.items():
        path_us = median_us(functools.partial(path_violation, arm, region, a, b), n // 4)
        print(
            f"path check, {name}: {path_us:6.2f} us, {path_us / floor:5.1f}x bare IK"
            f" ({floor:.2f} us){' (goal <= 10)' if name.startswith('a hold') else ''}"
        )
    rng = np.random.default_rng(1)
    pts = rng.uniform((-0.25, -0.25, -0.15), (0.25, 0.25, 0.30), size=(1_000_000, 3))
    batch_s = statistics.median(timeit.repeat(lambda: inverse_batch(arm, pts), number=1, repeat=5))
    feas_s = statistics.median(
        timeit.repeat(lambda: feasible_batch(arm, region, pts), number=1, repeat=3)
    )
    print(f"batch IK: {len(pts) / batch_s / 1e6:5.2f} M points/s (goal >= 2)")
    one_point = median_us(functools.partial(inverse_batch, arm, pts[:1]), n)
    print(f"numpy batch IK on a single point: {one_point:.1f} us (why one target goes plain-float)")
    print(f"batch IK + limits + region: {len(pts) / feas_s / 1e6:5.2f} M points/s")


if __name__ == "__main__":
    main()
