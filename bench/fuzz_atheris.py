"""One parser under atheris (libFuzzer, coverage-guided), with the properties of the seeded runs.

Started by ``bench/fuzz_parsers.py --engine atheris`` once per parser, as libFuzzer owns its
process: ``FUZZ_TARGET`` (index into ``all_targets()``), ``FUZZ_RUNS`` and ``FUZZ_SUMMARY`` (a
JSON file the counts are written to every 10,000 inputs and at the end) come from the
environment, libFuzzer's options (``-runs``, ``-seed``, ``-max_len``, the corpus directory) from
the command line. Each input is checked as it is and, for the framed parsers, once more with its
checksums recomputed (so coverage also grows behind the checksum checks).
"""

from __future__ import annotations

import dataclasses
import json
import os
import random
import sys
from pathlib import Path

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

with atheris.instrument_imports(include=["payload_ctrl"]):
    from tests.fuzzing.targets import ConfigTarget, PropertyBrokenError, Tally, all_targets


def main() -> None:
    target = all_targets()[int(os.environ["FUZZ_TARGET"])]
    if isinstance(target, ConfigTarget):
        target.round_trip_every = 10
    runs = int(os.environ["FUZZ_RUNS"])
    summary = Path(os.environ["FUZZ_SUMMARY"])
    tally = Tally()
    fixup = target.fixup

    def write() -> None:
        summary.write_text(json.dumps(dataclasses.asdict(tally)), encoding="utf-8")

    def one_input(data: bytes) -> None:
        tally.inputs += 1
        variants = [data]
        if fixup is not None:
            variants.append(fixup(data, random.Random(tally.inputs)))
        for variant in variants:
            try:
                target.check(variant, tally)
            except PropertyBrokenError as broken:
                tally.violations += 1
                if len(tally.first_failures) < 5:
                    tally.first_failures.append(f"violation: {broken} on {variant[:200].hex()}")
            except Exception as exc:  # an escape: the parser raised what it must not
                tally.escapes += 1
                if len(tally.first_failures) < 5:
                    tally.first_failures.append(f"escape: {exc!r} on {variant[:200].hex()}")
        if tally.inputs % 10_000 == 0 or tally.inputs >= runs:
            write()

    write()
    atheris.Setup(sys.argv, one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
