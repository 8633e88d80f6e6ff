"""Fuzz every parser that takes outside bytes: seeded, bounded, the counts printed.

The parsers and their properties are in ``tests/fuzzing/targets.py`` (the suite runs a few
thousand inputs of each; this runs a million). Two engines, each parser in its own process:

- ``mutator``: the seeded mutator of ``tests/fuzzing/mutator.py`` (repeatable input for input);
- ``atheris``: libFuzzer's coverage-guided mutation (``bench/fuzz_atheris.py``), started from the
  same seeds with a fixed ``-seed``; skipped with a note when atheris is not installed.

Run: ``.venv/bin/python bench/fuzz_parsers.py [--inputs N] [--seed S] [--engine E] [-k NAME]``
(``make fuzz``: both engines); exit 1 when any input escaped (raised what it must not) or broke a
property.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from tests.fuzzing.targets import ConfigTarget, Tally, all_targets, run  # noqa: E402


def _one(job: tuple[int, int, int]) -> tuple[str, Tally, float]:
    index, inputs, seed = job
    target = all_targets()[index]
    if isinstance(target, ConfigTarget):
        target.round_trip_every = 10
    started = time.perf_counter()
    tally = run(target, inputs, seed)
    return target.name, tally, time.perf_counter() - started


def _one_atheris(job: tuple[int, int, int]) -> tuple[str, Tally, float]:
    index, inputs, seed = job
    target = all_targets()[index]
    with tempfile.TemporaryDirectory(prefix="fuzz-corpus-") as tmp:
        corpus = Path(tmp) / "corpus"
        corpus.mkdir()
        for k, data in enumerate(target.seeds):
            (corpus / f"seed-{k}").write_bytes(data)
        summary = Path(tmp) / "summary.json"
        env = dict(
            os.environ, FUZZ_TARGET=str(index), FUZZ_RUNS=str(inputs), FUZZ_SUMMARY=str(summary)
        )
        started = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                str(HERE / "fuzz_atheris.py"),
                f"-runs={inputs}",
                f"-seed={seed}",
                f"-max_len={target.max_len}",
                "-print_final_stats=0",
                str(corpus),
            ],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            check=False,
        )
        secs = time.perf_counter() - started
        tally = Tally(**json.loads(summary.read_text(encoding="utf-8")))
    return target.name, tally, secs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(allow_abbrev=False, prog="bench/fuzz_parsers.py")
    parser.add_argument("--inputs", type=int, default=1_000_000, help="inputs per parser")
    parser.add_argument(
        "--atheris-inputs", type=int, help="inputs per parser for atheris (default: --inputs)"
    )
    parser.add_argument("--seed", type=int, default=20261215)
    parser.add_argument("--jobs", type=int, default=2, help="parsers fuzzed at once")
    parser.add_argument("-k", default="", help="only parsers whose name contains this")
    parser.add_argument(
        "--engine", choices=("mutator", "atheris", "both"), default="both", help="which fuzzer"
    )
    args = parser.parse_args(argv)
    names = [t.name for t in all_targets()]
    picked = [i for i, n in enumerate(names) if args.k in n]
    engines = ["mutator", "atheris"] if args.engine == "both" else [args.engine]
    if "atheris" in engines and importlib.util.find_spec("atheris") is None:
        print("atheris is not installed (pip install -e '.[fuzz]'): its runs are skipped")
        engines.remove("atheris")
    header = (
        f"{'parser':<32} {'inputs':>9} {'escapes':>7} {'broken':>6} {'bad-crc acc':>11}"
        f" {'accepted':>9} {'refused':>9} {'s':>7} {'inputs/s':>9}"
    )
    failed = False
    for engine in engines:
        inputs = args.inputs if engine == "mutator" else args.atheris_inputs or args.inputs
        jobs = [(i, inputs, args.seed + i) for i in picked]
        print(f"\n{engine}: {inputs} inputs per parser, seed {args.seed}", flush=True)
        print(header)
        if engine == "mutator":
            pool: ProcessPoolExecutor | ThreadPoolExecutor = ProcessPoolExecutor(args.jobs)
            work = _one
        else:  # each run is a process of its own already
            pool, work = ThreadPoolExecutor(args.jobs), _one_atheris
        with pool:
            for name, t, secs in pool.map(work, jobs):
                print(
                    f"{name:<32} {t.inputs:>9} {t.escapes:>7} {t.violations:>6}"
                    f" {t.wrong_checksum_accepts:>11} {t.accepted:>9} {t.refused:>9}"
                    f" {secs:>7.1f} {t.inputs / secs:>9.0f}",
                    flush=True,
                )
                for line in t.first_failures:
                    print(f"    {line[:300]}")
                failed |= bool(t.escapes or t.violations or t.wrong_checksum_accepts)
                failed |= t.inputs < inputs  # a run that stopped early
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
