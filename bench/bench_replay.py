"""Replay figures: the rate of a replay through the whole process against mavutil reading the
same .tlog in the same run, the time of a one-hour flight at 100 Hz attitude, and the replay's
peak memory on a short and on a long flight (flat: the same).

The flights are recorded by the project's own process in simulated time
(``sitl_scripts.sim_flight``: autopilot, ground station, emulated board); each replay runs in a
fresh child process so its peak RSS (VmHWM) is its own.

Run: ``.venv/bin/python bench/bench_replay.py [--minutes 60] [--short-minutes 6] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pymavlink import mavutil

from payload_ctrl.app.replay import replay
from payload_ctrl.config import default_config
from sitl_scripts.sim_flight import record_flight


def peak_rss_kb() -> int:
    """This process's peak resident set (kB)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return 0


def child(stem: Path) -> None:
    """Replay ``stem`` and print its figures as JSON (run in a fresh process)."""
    before = peak_rss_kb()
    t = time.perf_counter()
    result = replay(stem, default_config())
    seconds = time.perf_counter() - t
    print(
        json.dumps(
            {
                "seconds": seconds,
                "tlog_messages": result.mavlink_inputs + result.own_packets,
                "board_reports": result.board_reports,
                "divergences": result.divergences,
                "flight_s": result.duration_s,
                "rss_before_kb": before,
                "rss_peak_kb": peak_rss_kb(),
            }
        )
    )


def replay_in_child(stem: Path) -> dict[str, float]:
    out = subprocess.run(
        [sys.executable, __file__, "--child", str(stem)],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    figures: dict[str, float] = json.loads(out)
    return figures


def mavutil_rate(tlog: Path) -> tuple[int, float]:
    """Messages and seconds for mavutil to read the whole .tlog (as mavlogdump does)."""
    t = time.perf_counter()
    log = mavutil.mavlink_connection(str(tlog))
    n = 0
    while log.recv_match() is not None:
        n += 1
    return n, time.perf_counter() - t


def flight(folder: Path, minutes: float) -> Path:
    stem = folder / f"flight-{minutes:g}min"
    if not stem.with_suffix(".tlog").is_file():
        t = time.perf_counter()
        record_flight(stem, minutes * 60.0)
        print(f"  recorded {stem.name} in {time.perf_counter() - t:.1f} s", flush=True)
    return stem


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--short-minutes", type=float, default=6.0)
    parser.add_argument("--keep", help="folder for the flights (kept; reused when there)")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(Path(args.child))
        return
    folder = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench-replay-"))
    folder.mkdir(parents=True, exist_ok=True)
    print("simulated flights: ATTITUDE 100 Hz, HEARTBEAT 1 Hz, a move every 20 s, emulated board")
    short = flight(folder, args.short_minutes)
    long = flight(folder, args.minutes)
    s = replay_in_child(short)
    r = replay_in_child(long)
    n_mav, t_mav = mavutil_rate(long.with_suffix(".tlog"))
    rate = r["tlog_messages"] / r["seconds"]
    mav_rate = n_mav / t_mav
    print(f"replay of {args.minutes:g} min ({long.with_suffix('.tlog').stat().st_size / 1e6:.1f} MB"
          f" .tlog, {r['tlog_messages']:.0f} messages, {r['board_reports']:.0f} board reports):"
          f" {r['seconds']:.1f} s, {r['divergences']:.0f} divergences")  # fmt: skip
    print(f"  rate {rate:8.0f} messages/s through the process   mavutil reading the same .tlog"
          f" {mav_rate:8.0f} messages/s ({n_mav} in {t_mav:.1f} s)   ratio {rate / mav_rate:4.2f}x"
          " (goal >= 1.0x)")  # fmt: skip
    hour = r["seconds"] * 3600.0 / r["flight_s"]
    print(f"  one hour of flight replays in {hour:.1f} s (goal < 30 s)")
    grow = r["rss_peak_kb"] - s["rss_peak_kb"]
    print(f"  peak RSS {s['rss_peak_kb'] / 1024:.1f} MB for {args.short_minutes:g} min,"
          f" {r['rss_peak_kb'] / 1024:.1f} MB for {args.minutes:g} min: {grow / 1024:+.1f} MB"
          f" for {args.minutes / args.short_minutes:.0f}x the flight (goal: flat)")  # fmt: skip
    if not args.keep:
        for p in folder.iterdir():
            p.unlink()
        folder.rmdir()


if __name__ == "__main__":
    main()
