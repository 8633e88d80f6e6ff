"""Fuzz the MAVLink FTP server: seeded mutated requests, escapes and peak memory printed.

The requests, clients and rules are those of ``tests/mavlink/ftp_fuzz.py`` (the suite runs a
few thousand). Memory is Python's allocations during the run (tracemalloc peak); the floor is
the same run cut to 1,000 requests, so a ratio near 1 says the server's memory does not grow
with what it was sent.

Run: ``.venv/bin/python bench/fuzz_ftp.py [--inputs N] [--seed S]``; exit 1 when any request
escaped (raised) or got a reply that breaks a rule.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from payload_ctrl.tools.args import Parser

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tests.mavlink.ftp_fuzz import fuzz

FLOOR_INPUTS = 1000


def main(argv: list[str] | None = None) -> int:
    parser = Parser(description=__doc__.splitlines()[0])
    parser.add_argument("--inputs", type=int, default=100_000)
    parser.add_argument("--seed", type=int, default=20261223)
    args = parser.parse_args(argv)
    floor = fuzz(min(FLOOR_INPUTS, args.inputs), args.seed, measure_memory=True)
    started = time.perf_counter()
    tally = fuzz(args.inputs, args.seed, measure_memory=True)
    took = time.perf_counter() - started
    print(
        f"FTP fuzz: {tally.inputs} requests (seed {args.seed}), {tally.replies} replies "
        f"({tally.acks} ACK, {tally.naks} NAK), {tally.escapes} escapes (crashes), "
        f"{tally.violations} rule violations, at most {tally.max_sessions_seen} sessions open"
    )
    print(
        f"peak memory {tally.peak_bytes / 1024:.1f} KiB; floor ({floor.inputs} requests) "
        f"{floor.peak_bytes / 1024:.1f} KiB: x{tally.peak_bytes / max(floor.peak_bytes, 1):.2f}"
    )
    print(f"{tally.inputs / took:,.0f} requests/s (tracemalloc on)")
    for failure in tally.first_failures:
        print("  ", failure)
    return 1 if tally.escapes or tally.violations else 0


if __name__ == "__main__":
    raise SystemExit(main())
