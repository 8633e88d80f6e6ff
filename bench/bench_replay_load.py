"""Exact replays under load: the system test's capture (``tests/system/test_replay_exact.py``)
recorded while two busy loops share the cores, then replayed, ``--runs`` times (default 10).

Each run starts the real processes (emulated board, simulated vehicle, ``payload-ctrl run``),
flies the demo's capture cycle with two ``while True: pass`` processes spinning beside them,
stops the controller and replays its recording. A run is exact when the replay makes the same
decisions with every board command bit for bit (goals, speeds, magnet) the recorded one. Prints
one line a run and the count; exit 1 unless every run was exact. About 15 s a run.

Run: ``.venv/bin/python bench/bench_replay_load.py [--runs 10] [--keep DIR]`` (``make bench``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tests.system.loaded import record_loaded_capture, replay_recorded


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--keep", type=Path, help="keep the recordings in this folder")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="replay-load-") as tmp:
        folder = args.keep or Path(tmp)
        exact = 0
        for k in range(args.runs):
            started = time.monotonic()
            stem = record_loaded_capture(folder / f"run{k}")
            result, inexact = replay_recorded(stem)
            ok = result.same and inexact == 0
            exact += ok
            first = result.first_divergence or {}
            print(
                f"run {k + 1}: {'exact' if ok else 'DIFFERS'}: {result.divergences} differences,"
                f" {inexact} commands not bit for bit, {result.board['recorded']} commands,"
                f" {result.answers['recorded']} answers, {time.monotonic() - started:.1f} s"
                + (
                    f"; first: {first.get('recorded')} / {first.get('reproduced')}" if first else ""
                ),
                flush=True,
            )
    print(f"{exact} of {args.runs} recordings made under two busy loops replayed exactly")
    return 0 if exact == args.runs else 1


if __name__ == "__main__":
    sys.exit(main())
