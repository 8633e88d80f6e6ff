"""The controller under a flood of new UDP senders, against itself without one (same run).

The real processes: the emulated board (``python -m mcu_emulator --start-parked``), the
simulated vehicle (ATTITUDE 50 Hz, routing) and the controller on ``udpin``. The bench is a
ground station on a direct UDP link to the controller (HEARTBEAT 1 Hz). Three windows, one after
the other:

- **floor**: no flood;
- **flood**: ``--senders`` one-shot senders (``sitl_scripts.flood``: each datagram from a new
  socket, half garbage, half valid GCS heartbeats) at ``--rate`` a second;
- **after**: the flood is over (pymavlink's ``udpin`` never recovered: it kept every sender).

In each: the PAYLOAD_ARM_STATUS rate the ground station receives (Hz), MOVE -> first
COMMAND_ACK latency (p50, p90; moves alternate between two BODY_FRD points, each sent after the
previous one's final ACK), and the controller's CPU share of one core (/proc/PID/stat). Ratios
are against the floor. ``--code DIR`` runs the controller from another checkout (e.g. one
before the bounded peer table) with this bench's interpreter.

Run: ``.venv/bin/python bench/bench_flood.py [--senders 20000] [--rate 8000] [--window 6]``.
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.tools.demo import free_udp_port, stop_process

MOVE = 47100
BODY_FRD = 12
TARGETS_M = [(0.05, 0.0, 0.25), (0.10, 0.0, 0.23)]
IN_PROGRESS = 5
ACK_TIMEOUT_S = 5.0


@dataclass
class Window:
    """What one window measured."""

    name: str
    seconds: float = 0.0
    statuses: int = 0
    latencies_ms: list[float] = field(default_factory=list)
    lost_moves: int = 0
    cpu_s: float = 0.0

    @property
    def status_hz(self) -> float:
        return self.statuses / self.seconds if self.seconds else 0.0

    @property
    def cpu_pct(self) -> float:
        return 100.0 * self.cpu_s / self.seconds if self.seconds else 0.0

    def pct(self, q: int) -> float:
        if len(self.latencies_ms) < 2:
            return self.latencies_ms[0] if self.latencies_ms else float("nan")
        return statistics.quantiles(self.latencies_ms, n=100)[q - 1]


class Station:
    """The bench's ground station: a UDP socket to the controller, sysid 255 / compid 190."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.dest = ("127.0.0.1", port)
        self.mav = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.next_heartbeat = 0.0
        self.statuses = 0

    def send(self, msg: Any) -> None:
        self.sock.sendto(msg.pack(self.mav), self.dest)

    def pump(self) -> list[Any]:
        """Heartbeat when due; the COMMAND_ACKs read (statuses are counted)."""
        now = time.monotonic()
        if now >= self.next_heartbeat:
            self.next_heartbeat = now + 1.0
            self.send(self.mav.heartbeat_encode(6, 8, 0, 0, 4))
        acks: list[Any] = []
        while True:
            try:
                data = self.sock.recv(65536)
            except BlockingIOError:
                return acks
            for msg in self.mav.parse_buffer(data) or []:
                kind = msg.get_type()
                if kind == "PAYLOAD_ARM_STATUS":
                    self.statuses += 1
                elif kind == "COMMAND_ACK" and msg.command == MOVE:
                    acks.append(msg)


def cpu_s(pid: int) -> float:
    """User + system CPU time of ``pid`` (s)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def measure(
    station: Station, controller: subprocess.Popen[str], window: Window, until: Any
) -> Window:
    """Moves one after the other until ``until()`` is true; the window's figures."""
    start, cpu0, statuses0 = time.monotonic(), cpu_s(controller.pid), station.statuses
    i = 0
    while not until():
        x, y, z = TARGETS_M[i % 2]
        i += 1
        station.pump()
        sent = time.perf_counter()
        station.send(station.mav.command_long_encode(1, 50, MOVE, 0, BODY_FRD, 0, 0, 0, x, y, z))
        first: float | None = None
        deadline = time.monotonic() + ACK_TIMEOUT_S
        final = False
        while not final and time.monotonic() < deadline:
            for ack in station.pump():
                if first is None:
                    first = (time.perf_counter() - sent) * 1e3
                final = final or ack.result != IN_PROGRESS
            time.sleep(0.0005)
        if first is None:
            window.lost_moves += 1
        else:
            window.latencies_ms.append(first)
    window.seconds = time.monotonic() - start
    window.cpu_s = cpu_s(controller.pid) - cpu0
    window.statuses = station.statuses - statuses0
    return window


def main() -> None:
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.splitlines()[0])
    parser.add_argument("--senders", type=int, default=20_000)
    parser.add_argument("--rate", type=float, default=8_000.0, help="flood datagrams a second")
    parser.add_argument("--window", type=float, default=6.0, help="floor and after windows (s)")
    parser.add_argument("--code", type=Path, help="run the controller from this checkout")
    args = parser.parse_args()

    py = sys.executable
    env = dict(os.environ)
    if args.code is not None:  # ``-m`` puts the working directory first on the path
        args.code = args.code.resolve()
        env["PYTHONPATH"] = str(args.code)
    port = free_udp_port()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        link = folder / "board-pty"
        procs: list[subprocess.Popen[str]] = []
        try:
            board = subprocess.Popen(
                [py, "-m", "mcu_emulator", "--start-parked", "--link", str(link)],
                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
            )  # fmt: skip
            procs.append(board)
            assert board.stdout is not None
            board.stdout.readline()
            with (folder / "controller.log").open("w") as log:
                controller = subprocess.Popen(
                    [py, "-m", "payload_ctrl.cli", "run", "--mavlink", f"udpin:127.0.0.1:{port}",
                     "--board", str(link), "--log", str(folder / "rec")],
                    stdout=subprocess.DEVNULL, stderr=log, text=True, env=env, cwd=args.code,
                )  # fmt: skip
            procs.append(controller)
            procs.append(
                subprocess.Popen(
                    [py, "-m", "sitl_scripts.vehicle", "--link", f"udpout:127.0.0.1:{port}"],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                    text=True,
                )
            )
            station = Station(port)
            end = time.monotonic() + 10.0
            while station.statuses < 5 and time.monotonic() < end:
                station.pump()
                time.sleep(0.01)
            if station.statuses < 5:
                log_text = (folder / "controller.log").read_text()
                raise SystemExit(f"the controller did not start:\n{log_text}")
            time.sleep(1.0)  # the arm parked, the autopilot latched
            station.pump()

            floor_end = time.monotonic() + args.window
            floor = measure(
                station, controller, Window("floor"), lambda: time.monotonic() > floor_end
            )
            flooder = subprocess.Popen(
                [py, "-m", "sitl_scripts.flood", "--port", str(port),
                 "--senders", str(args.senders), "--rate", str(args.rate)],
                stdout=subprocess.PIPE, text=True,
            )  # fmt: skip
            procs.append(flooder)
            flood = measure(
                station, controller, Window("flood"), lambda: flooder.poll() is not None
            )
            after_end = time.monotonic() + args.window
            after = measure(
                station, controller, Window("after"), lambda: time.monotonic() > after_end
            )
        finally:
            for proc in reversed(procs):
                stop_process(proc)
        peers = [
            ln for ln in (folder / "controller.log").read_text().splitlines() if "UDP peers" in ln
        ]

    print(f"flood: {args.senders} one-shot senders at {args.rate:.0f}/s; controller from "
          f"{args.code or 'this checkout'}")  # fmt: skip
    print(f"{'window':<7} {'s':>5} {'status Hz':>10} {'moves':>6} {'lost':>5} "
          f"{'ACK p50 ms':>11} {'p90 ms':>8} {'CPU %':>6}")  # fmt: skip
    for w in (floor, flood, after):
        print(f"{w.name:<7} {w.seconds:5.1f} {w.status_hz:10.1f} {len(w.latencies_ms):6d} "
              f"{w.lost_moves:5d} {w.pct(50):11.2f} {w.pct(90):8.2f} {w.cpu_pct:6.1f}")  # fmt: skip
    for w in (flood, after):
        rate, ack = w.status_hz / floor.status_hz, w.pct(50) / floor.pct(50)
        cpu = w.cpu_pct / max(floor.cpu_pct, 0.1)
        print(f"{w.name}/floor: status rate x{rate:.2f}, ACK p50 x{ack:.2f}, CPU x{cpu:.2f}")
    if peers:
        print("controller at exit:", peers[-1].split("UDP peers: ", 1)[1])


if __name__ == "__main__":
    main()
