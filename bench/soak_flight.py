"""An hour of simulated flight in accelerated time (sitl_scripts/soak.py): repeated captures and
random faults through the whole process, judged by the board's truth.

Prints the verdict (0 must be 0: region violations, motions and magnet changes without a request,
packets and bytes missing from the recording, unanswered requests, internal errors), the speed
against real time, and the floor measured in the same run: pymavlink's parse_buffer reading the
flight's own .tlog (what reading the inputs alone costs). ``--duration`` shortens it.
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.recording import read_tlog
from sitl_scripts.soak import Soak


def main() -> int:
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__)
    parser.add_argument("--duration", type=float, default=3600.0, help="simulated seconds")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        soak = Soak(args.duration, args.seed, Path(folder))
        verdict = soak.run()
        packets = [p for _, p in read_tlog(soak.stem.with_suffix(".tlog"))]
        mav = dialect.MAVLink(None)
        mav.robust_parsing = True
        t0 = time.perf_counter()
        for packet in packets:
            mav.parse_buffer(packet)
        floor_s = time.perf_counter() - t0
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"flight soak, seed {args.seed}: {verdict.simulated_s:.0f} s simulated in")
    print(f"  {verdict.wall_s:.1f} s ({verdict.simulated_s / verdict.wall_s:.1f}x real time)")
    print(f"  captures {verdict.captures}, requests {verdict.requests}, results {verdict.results}")
    print(f"  faults {verdict.faults}")
    print(f"  magnet changes {verdict.magnet_changes}")
    for name in (
        "region_violations",
        "motions_without_request",
        "magnet_changes_without_request",
        "tlog_missing",
        "board_bytes_missing",
        "unanswered",
        "internal_errors",
    ):
        print(f"  {name}: {getattr(verdict, name)} (must be 0)")
    print(
        f"  floor: parse_buffer of the same {len(packets)} recorded packets {floor_s:.2f} s;"
        f" the flight took {verdict.wall_s / floor_s:.0f}x that"
    )
    print(f"  max RSS {rss_mb:.0f} MB")
    print("PASS" if verdict.ok else "FAIL")
    return 0 if verdict.ok else 1


if __name__ == "__main__":
    sys.exit(main())
