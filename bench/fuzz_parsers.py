"""Fuzz every parser that takes outside bytes: seeded, bounded, the counts printed.

The parsers and their properties are in ``tests/fuzzing/targets.py`` (the suite runs a few
thousand inputs of each; this runs a million). Each target runs in its own process.

Run: ``.venv/bin/python bench/fuzz_parsers.py [--inputs N] [--seed S] [-k NAME]`` (``make fuzz``);
exit 1 when any input escaped (raised what it must not) or broke a property.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tests.fuzzing.targets import ConfigTarget, Tally, all_targets, run


def _one(job: tuple[int, int, int]) -> tuple[str, Tally, float]:
    index, inputs, seed = job
    target = all_targets()[index]
    if isinstance(target, ConfigTarget):
        target.round_trip_every = 10
    started = time.perf_counter()
    tally = run(target, inputs, seed)
    return target.name, tally, time.perf_counter() - started


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench/fuzz_parsers.py")
    parser.add_argument("--inputs", type=int, default=1_000_000, help="inputs per parser")
    parser.add_argument("--seed", type=int, default=20261215)
    parser.add_argument("--jobs", type=int, default=2, help="parsers fuzzed at once")
    parser.add_argument("-k", default="", help="only parsers whose name contains this")
    args = parser.parse_args(argv)
    names = [t.name for t in all_targets()]
    jobs = [(i, args.inputs, args.seed + i) for i, n in enumerate(names) if args.k in n]
    print(f"{args.inputs} inputs per parser, seed {args.seed}", flush=True)
    header = (
        f"{'parser':<32} {'inputs':>9} {'escapes':>7} {'broken':>6} {'bad-crc acc':>11}"
        f" {'accepted':>9} {'refused':>9} {'s':>7} {'inputs/s':>9}"
    )
    print(header)
    failed = False
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for name, t, secs in pool.map(_one, jobs):
            print(
                f"{name:<32} {t.inputs:>9} {t.escapes:>7} {t.violations:>6}"
                f" {t.wrong_checksum_accepts:>11} {t.accepted:>9} {t.refused:>9}"
                f" {secs:>7.1f} {t.inputs / secs:>9.0f}",
                flush=True,
            )
            for line in t.first_failures:
                print(f"    {line[:300]}")
            failed |= bool(t.escapes or t.violations or t.wrong_checksum_accepts)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
