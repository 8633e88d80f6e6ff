"""Replay figures: the rate of a replay through the whole process against mavutil reading the
same .tlog in the same run, the time of a one-hour flight at 100 Hz attitude, and the replay's
peak memory on a short and on a long flight (flat: the same).

The flights are recorded by the project's own process in simulated time
(``sitl_scripts.sim_flight``: autopilot, ground station, emulated board); each replay runs in a
fresh child process so its peak RSS (VmHWM) is its own.

The rate is measured on the short flight, replay and mavutil alternated over a few rounds, in
CPU seconds of each (the machine is shared: wall times swing with its load), as the median of
the ratios: for the sources, and for the compiled copy (``payload_ctrl/tools/native.py``, built
first when it is not the sources' build; ``--no-native`` skips it), which ``payload-ctrl replay``
runs when it is there. The hour and the memory are the copy's when it is built.

The whole command, as an operator runs it: ``payload-ctrl replay STEM --quiet`` in a process of
its own, its CPU with its children's (the compiled copy's child included), start-up and imports
counted, on the short and on the long flight: compiled (the parent hands off before its heavy
imports) and from the sources (``PAYLOAD_CTRL_NATIVE=0``), each as a rate against the floor: a
process that imports pymavlink and reads the same .tlog with mavutil, also whole.

Run: ``.venv/bin/python bench/bench_replay.py [--minutes 60] [--short-minutes 6] [--rounds 3]
[--keep DIR]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pymavlink import mavutil

from payload_ctrl.app.replay import replay
from payload_ctrl.config import default_config
from payload_ctrl.tools import native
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
    t, cpu = time.perf_counter(), time.process_time()
    result = replay(stem, default_config())
    seconds, cpu_seconds = time.perf_counter() - t, time.process_time() - cpu
    print(
        json.dumps(
            {
                "seconds": seconds,
                "cpu_seconds": cpu_seconds,
                "tlog_messages": result.mavlink_inputs + result.own_packets,
                "board_reports": result.board_reports,
                "divergences": result.divergences,
                "flight_s": result.duration_s,
                "rss_before_kb": before,
                "rss_peak_kb": peak_rss_kb(),
                "native": native.running_native(),
            }
        )
    )


def replay_in_child(stem: Path, compiled: bool) -> dict[str, float]:
    """The child's figures; ``compiled``: with the compiled copy first on its path."""
    out = subprocess.run(
        [sys.executable, "-P", __file__, "--child", str(stem)],
        check=True,
        capture_output=True,
        text=True,
        env=native.child_env() if compiled else None,
    ).stdout
    figures: dict[str, float] = json.loads(out)
    return figures


def mavutil_rate(tlog: Path) -> tuple[int, float]:
    """Messages and CPU seconds for mavutil to read the whole .tlog (as mavlogdump does)."""
    cpu = time.process_time()
    log = mavutil.mavlink_connection(str(tlog))
    n = 0
    while log.recv_match() is not None:
        n += 1
    return n, time.process_time() - cpu


MAVUTIL_READER = (
    "import sys\n"
    "from pymavlink import mavutil\n"
    "log = mavutil.mavlink_connection(sys.argv[1])\n"
    "while log.recv_match() is not None:\n"
    "    pass\n"
)
"""The floor of the whole command: a process that reads the whole .tlog with mavutil."""


def whole_command_cpu(argv: list[str], env: dict[str, str] | None = None) -> float:
    """CPU seconds (user + system) of the process ``argv`` and its children, start to end."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(argv, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def whole_commands(stem: Path, compiled: bool) -> dict[str, float]:
    """CPU seconds of the whole ``payload-ctrl replay`` from the sources, compiled (when built),
    and of the mavutil reader, one after the other on ``stem``."""
    replay_cmd = [sys.executable, "-m", "payload_ctrl.cli", "replay", str(stem), "--quiet"]
    figures = {
        "sources": whole_command_cpu(replay_cmd, {**os.environ, native.ENV_SWITCH: "0"}),
        "mavutil": whole_command_cpu(
            [sys.executable, "-c", MAVUTIL_READER, str(stem.with_suffix(".tlog"))]
        ),
    }
    if compiled:
        figures["compiled"] = whole_command_cpu(replay_cmd)
    return figures


def print_whole(minutes: float, messages: float, runs: list[dict[str, float]]) -> None:
    """The whole command's figures on one flight: CPU and the rate against the floor."""
    floor = statistics.median(r["mavutil"] for r in runs)
    print(f"the whole command on {minutes:g} min ({messages:.0f} .tlog messages), {len(runs)}"
          f" run(s), CPU with start-up; floor, a mavutil reader: {floor:.2f} s")  # fmt: skip
    for engine in ("compiled", "sources"):
        if engine not in runs[0]:
            continue
        cpu = statistics.median(r[engine] for r in runs)
        ratios = ", ".join(f"{r['mavutil'] / r[engine]:.2f}" for r in runs)
        print(f"  payload-ctrl replay, {engine:<8} {cpu:7.2f} s CPU   rate"
              f" {floor / cpu:4.2f}x the floor (runs {ratios})")  # fmt: skip


def flight(folder: Path, minutes: float) -> Path:
    stem = folder / f"flight-{minutes:g}min"
    if not stem.with_suffix(".tlog").is_file():
        t = time.perf_counter()
        record_flight(stem, minutes * 60.0)
        print(f"  recorded {stem.name} in {time.perf_counter() - t:.1f} s", flush=True)
    return stem


def main() -> None:
    parser = argparse.ArgumentParser(allow_abbrev=False)
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--short-minutes", type=float, default=6.0)
    parser.add_argument("--rounds", type=int, default=3, help="alternated rate measurements")
    parser.add_argument("--keep", help="folder for the flights (kept; reused when there)")
    parser.add_argument("--no-native", action="store_true", help="the sources only")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(Path(args.child))
        return
    compiled = not args.no_native and native.main([]) == 0 and native.status() == "fresh"
    folder = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench-replay-"))
    folder.mkdir(parents=True, exist_ok=True)
    print("simulated flights: ATTITUDE 100 Hz, HEARTBEAT 1 Hz, a move every 20 s, emulated board")
    short = flight(folder, args.short_minutes)
    long = flight(folder, args.minutes)
    # the rate: replay and mavutil of the short flight alternated, so both see the same load
    # (the shared machine's speed drifts by 2x within minutes); the median of the ratios
    ratios, rates, mav_rates = [], [], []
    native_ratios, native_rates = [], []
    # mavutil's dialect module loads at the first connection: start-up, as the replay's imports
    # are (its child imports before it times), so it is loaded before the rounds
    mavutil.mavlink_connection(str(short.with_suffix(".tlog"))).close()
    for _ in range(args.rounds):
        s = replay_in_child(short, compiled=False)
        n_mav, t_mav = mavutil_rate(short.with_suffix(".tlog"))
        rates.append(s["tlog_messages"] / s["cpu_seconds"])
        mav_rates.append(n_mav / t_mav)
        ratios.append(rates[-1] / mav_rates[-1])
        if compiled:
            c = replay_in_child(short, compiled=True)
            assert c["native"] and c["divergences"] == s["divergences"]
            native_rates.append(c["tlog_messages"] / c["cpu_seconds"])
            native_ratios.append(native_rates[-1] / mav_rates[-1])
    r = replay_in_child(long, compiled=compiled)
    print(f"rate on {args.short_minutes:g} min ({s['tlog_messages']:.0f} .tlog messages,"
          f" {s['board_reports']:.0f} board reports, {s['divergences']:.0f} divergences),"
          f" {args.rounds} alternated rounds; mavutil reading the same .tlog"
          f" {statistics.median(mav_rates):8.0f} messages/CPU s:")  # fmt: skip
    rounds = ", ".join(f"{x:.2f}" for x in ratios)
    print(f"  replay, the sources        {statistics.median(rates):8.0f} messages/CPU s   ratio"
          f" {statistics.median(ratios):4.2f}x (rounds {rounds})")  # fmt: skip
    if compiled:
        print(f"  replay, the compiled copy  {statistics.median(native_rates):8.0f} messages/CPU s"
              f"   ratio {statistics.median(native_ratios):4.2f}x (rounds"
              f" {', '.join(f'{x:.2f}' for x in native_ratios)}; goal >= 1.0x)")  # fmt: skip
    else:
        print("  (no compiled copy: goal >= 1.0x is for the copy)")
    engine = "the compiled copy" if r["native"] else "the sources"
    print(f"replay of {args.minutes:g} min ({long.with_suffix('.tlog').stat().st_size / 1e6:.1f} MB"
          f" .tlog, {r['tlog_messages']:.0f} messages, {r['board_reports']:.0f} board reports),"
          f" {engine}: {r['seconds']:.1f} s ({r['cpu_seconds']:.1f} s of CPU),"
          f" {r['divergences']:.0f} divergences,"
          f" {r['tlog_messages'] / r['cpu_seconds']:.0f} messages/CPU s")  # fmt: skip
    hour = r["seconds"] * 3600.0 / r["flight_s"]
    hour_cpu = r["cpu_seconds"] * 3600.0 / r["flight_s"]
    print(f"  one hour of flight replays in {hour:.1f} s, {hour_cpu:.1f} s of CPU (goal < 30 s)")
    if compiled:
        s = c  # the same engine as the long flight's, for the memory
    grow = r["rss_peak_kb"] - s["rss_peak_kb"]
    print(f"  peak RSS {s['rss_peak_kb'] / 1024:.1f} MB for {args.short_minutes:g} min,"
          f" {r['rss_peak_kb'] / 1024:.1f} MB for {args.minutes:g} min: {grow / 1024:+.1f} MB"
          f" for {args.minutes / args.short_minutes:.0f}x the flight (goal: flat)")  # fmt: skip
    # the whole command, alternated with its floor on the short flight, once on the long one
    print_whole(
        args.short_minutes,
        s["tlog_messages"],
        [whole_commands(short, compiled) for _ in range(args.rounds)],
    )
    print_whole(args.minutes, r["tlog_messages"], [whole_commands(long, compiled)])
    if not args.keep:
        for p in folder.iterdir():
            p.unlink()
        folder.rmdir()


if __name__ == "__main__":
    main()
