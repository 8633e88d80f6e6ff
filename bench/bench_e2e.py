"""End-to-end figures of the payload-ctrl process, against a bare UDP-to-pty relay in the same run.

- **latency**: a COMMAND_LONG MAV_CMD_PAYLOAD_MOVE (BODY_FRD) datagram sent on UDP to the
  controller's port, to the last byte of the ARM_COMMAND frame it causes read on the pty master.
  The bench is the board (the pty master: a STATUS at the goal for every command, so the move
  completes; the arm's INFO for INFO_REQUEST; STATUS at 20 Hz), the autopilot (HEARTBEAT 1 Hz,
  ATTITUDE 100 Hz) and the ground station. The floor is a relay process (recv on UDP, write to a
  pty) given a datagram holding an ARM_COMMAND frame, timed the same way, samples interleaved.
  The figure is the ratio of the p50s; goals: at most LATENCY_GOAL_X the relay's, p99 < 1 ms.
- **CPU share of one core** and **RSS** of the controller over a window at the nominal rates
  (recording on), from /proc/PID/task/*/schedstat (ns) and /proc/PID/status (VmRSS); the floor
  is a bare pymavlink listener (``--listener``: select, recv, ``parse_buffer``) sent the same
  autopilot streams in the same window. The figure is the ratio to it; goals: at most
  CPU_GOAL_X the listener, < 120 MB.
- **in-process**: ``PayloadProcess.step`` for a waiting MOVE datagram in the bench's own
  process (no wake-ups), to the ARM_COMMAND frame written and for the whole step.
- **start to first HEARTBEAT**: from starting the process to its first HEARTBEAT received on
  UDP (the bench sends every 10 ms from the start, so the controller hears a peer at once).

Moves go one at a time, each after the previous one's final ACK plus a gap, far slower than the
UART pacing (19 bytes x 10 bits / 115200 baud = 1.65 ms a frame).
Run: ``.venv/bin/python bench/bench_e2e.py [--samples 300] [--window 5]``.
"""

from __future__ import annotations

import argparse
import math
import os
import select
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mavlink_defs.generated import payload_ctrl as dialect
from mcu_emulator.firmware import FirmwareConfig
from mcu_emulator.firmware.reports import info_report
from mcu_emulator.firmware.servos import ServoState
from payload_ctrl.board.framing import BacaDecoder, encode
from payload_ctrl.board.protocol import (
    COMMAND_IDS,
    NO_SERVO_ID,
    ArmCommand,
    InfoRequest,
    MagnetOp,
    MagnetReport,
    StatusBits,
)
from payload_ctrl.board.reports import ServoReport, StatusReport
from payload_ctrl.core.events import NO_SEQ
from payload_ctrl.core.identity import AX12A_MODEL
from payload_ctrl.tools.demo import free_udp_port, stop_process

ARM_COMPID = 50
MAV_CMD_PAYLOAD_MOVE = 47100
MAV_CMD_SET_MESSAGE_INTERVAL = 511
FRAME_BODY_FRD = 12
TARGETS_M = [(0.05, 0.0, 0.25), (0.10, 0.0, 0.23)]
"""Two BODY_FRD points the moves alternate between (each a new move)."""
LATENCY_GOAL_X, CPU_GOAL_X = 3.0, 2.0
"""Goals: p50 at most this many times the relay's, CPU the bare listener's, in the same run."""
ATTITUDE_HZ = 100.0
BOARD_STATUS_HZ = 20.0
GAP_S = 0.004
"""Pause after a move's final ACK (or a relay sample) before the next sample."""
SAMPLE_TIMEOUT_S = 1.0


def now_s() -> float:
    return time.perf_counter()


def open_pty() -> tuple[int, int, str]:
    """A raw pty pair: (master fd, slave fd, slave path)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    return master, slave, os.ttyname(slave)


def relay_main(path: str) -> int:
    """The floor: receive datagrams on UDP and write each to the pty ``path`` as it is."""
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(fd)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    print(sock.getsockname()[1], flush=True)
    while True:
        os.write(fd, sock.recv(65536))


def listener_main() -> int:
    """The CPU floor: a bare pymavlink process taking the autopilot's streams off UDP.

    It waits in ``select`` with the controller's longest sleep and parses every datagram with
    ``parse_buffer``: what any Python MAVLink peer pays to hear the same traffic.
    """
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    print(sock.getsockname()[1], flush=True)
    mav = dialect.MAVLink(None)
    mav.robust_parsing = True
    while True:
        ready, _, _ = select.select([sock], [], [], 0.05)
        if ready:
            mav.parse_buffer(sock.recv(65536))


@dataclass
class BoardEnd:
    """The board side of a pty: decodes command frames, answers with STATUS frames."""

    master: int
    ticks: tuple[int, int, int]
    decoder: BacaDecoder = field(default_factory=lambda: BacaDecoder(COMMAND_IDS))
    last_seq: int = NO_SEQ

    def read(self) -> list[ArmCommand]:
        """The ARM_COMMAND frames completed by what is waiting on the master now; an
        INFO_REQUEST is answered at once (the controller moves nothing before an INFO)."""
        out: list[ArmCommand] = []
        while True:
            try:
                data = os.read(self.master, 4096)
            except BlockingIOError:
                return out
            for m in self.decoder.feed(data):
                if isinstance(m, ArmCommand):
                    out.append(m)
                elif isinstance(m, InfoRequest):
                    self.info()

    def info(self) -> None:
        """INFO as the firmware builds it: the arm's servo ids, each an AX-12A."""
        config = FirmwareConfig.for_arm()
        servos = [ServoState(answered=True, model=AX12A_MODEL) for _ in config.servo_ids]
        os.write(self.master, encode(info_report(config, servos, NO_SERVO_ID)))

    def status(self) -> None:
        frame = encode(
            StatusReport(
                last_seq=self.last_seq,
                boot_count=1,
                flags=StatusBits.NONE,
                magnet=MagnetReport.OFF,
                moving=(False, False, False),
                voltage_dv=120,
                rx_errors=0,
                servos=(
                    ServoReport(self.ticks[0], 0, 0, 30),
                    ServoReport(self.ticks[1], 0, 0, 30),
                    ServoReport(self.ticks[2], 0, 0, 30),
                ),
            )
        )
        os.write(self.master, frame)

    def arrive(self, cmd: ArmCommand) -> None:
        """The servos are at the goal at once (so the move completes); STATUS says so."""
        self.ticks, self.last_seq = cmd.goal_ticks, cmd.seq
        self.status()


@dataclass
class Peer:
    """A UDP endpoint of the bench speaking the dialect as ``sysid``/``compid``."""

    sysid: int
    compid: int
    dest: tuple[str, int]
    sock: socket.socket = field(init=False)
    mav: Any = field(init=False)

    def __post_init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = dialect.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        self.mav.robust_parsing = True

    also: tuple[str, int] | None = None
    """A second receiver of everything sent (the CPU floor's listener)."""

    def send(self, msg: Any) -> None:
        packet = msg.pack(self.mav)
        self.sock.sendto(packet, self.dest)
        if self.also is not None:
            self.sock.sendto(packet, self.also)

    def receive(self) -> list[Any]:
        out: list[Any] = []
        while True:
            try:
                data = self.sock.recv(65536)
            except (BlockingIOError, ConnectionRefusedError):
                return out
            out += [m for m in self.mav.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]


class Bench:
    """The controller under test with its pty board, autopilot and ground station."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.master, self.slave, self.pty_path = open_pty()
        self.board = BoardEnd(self.master, FirmwareConfig.for_arm().park_ticks)
        port = free_udp_port()
        self.autopilot = Peer(1, 1, ("127.0.0.1", port))
        self.gcs = Peer(255, 190, ("127.0.0.1", port))
        self.started_s = now_s()
        self.proc = subprocess.Popen(
            [
                sys.executable, "-m", "payload_ctrl.cli", "run",
                "--mavlink", f"udpin:127.0.0.1:{port}",
                "--board", self.pty_path,
                "--log", str(folder / "bench"),
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=open(folder / "controller.stderr", "w"),  # noqa: SIM115 - lives with the process
        )  # fmt: skip
        self.first_heartbeat_s: float | None = None
        self._next_attitude = self._next_heartbeat = self._next_status = now_s()
        self._boot = now_s()
        self.acks: list[Any] = []
        self.attitudes_sent = 0
        self.arm_state: int | None = None

    # ------------------------------------------------------------ background traffic

    def timers(self, t: float) -> None:
        """Autopilot HEARTBEAT and ATTITUDE, board STATUS, when due."""
        if t >= self._next_heartbeat:
            self._next_heartbeat = t + (0.01 if self.first_heartbeat_s is None else 1.0)
            self.autopilot.send(self.autopilot.mav.heartbeat_encode(2, 3, 1, 0, 4))
        if t >= self._next_attitude:
            self._next_attitude += 1.0 / ATTITUDE_HZ
            if self._next_attitude < t:
                self._next_attitude = t + 1.0 / ATTITUDE_HZ
            ms = int((t - self._boot) * 1000)
            roll = 0.03 * math.sin(2 * math.pi * 0.5 * (t - self._boot))
            self.autopilot.send(
                self.autopilot.mav.attitude_encode(ms, roll, 0.0, 0.3, 0.0, 0.0, 0.0)
            )
            self.attitudes_sent += 1
        if t >= self._next_status:
            self._next_status = t + 1.0 / BOARD_STATUS_HZ
            self.board.status()

    def next_timer(self) -> float:
        return min(self._next_attitude, self._next_heartbeat, self._next_status)

    def drain_udp(self, t: float) -> None:
        for msg in self.autopilot.receive():
            if msg.get_type() == "COMMAND_LONG" and msg.command == MAV_CMD_SET_MESSAGE_INTERVAL:
                self.autopilot.send(
                    self.autopilot.mav.command_ack_encode(msg.command, 0, 0, 0, 1, ARM_COMPID)
                )
            self._heard(msg, t)
        for msg in self.gcs.receive():
            if msg.get_type() == "COMMAND_ACK" and msg.result != 5:
                self.acks.append(msg)
            self._heard(msg, t)

    def _heard(self, msg: Any, t: float) -> None:
        if msg.get_type() == "PAYLOAD_ARM_STATUS":
            self.arm_state = msg.arm_state
        if (
            self.first_heartbeat_s is None
            and msg.get_type() == "HEARTBEAT"
            and msg.get_srcComponent() == ARM_COMPID
        ):
            self.first_heartbeat_s = t - self.started_s

    def wait(self, until: float, extra: tuple[int, ...] = ()) -> list[int]:
        """Select on the pty master, both sockets and ``extra`` fds until a fd or a timer."""
        fds = [self.master, self.autopilot.sock.fileno(), self.gcs.sock.fileno(), *extra]
        timeout = max(0.0, min(until, self.next_timer()) - now_s())
        ready, _, _ = select.select(fds, [], [], timeout)
        return ready

    def run_for(self, seconds: float, condition: Callable[[], bool] = lambda: False) -> None:
        """Keep the background traffic going for ``seconds`` or until ``condition()``."""
        end = now_s() + seconds
        while now_s() < end and not condition():
            self.wait(end)
            t = now_s()
            self.timers(t)
            self.drain_udp(t)
            for cmd in self.board.read():
                self.board.arrive(cmd)

    def close(self) -> None:
        stop_process(self.proc)
        for fd in (self.master, self.slave):
            os.close(fd)


def controller_sample(bench: Bench, k: int) -> float | None:
    """Seconds from the MOVE datagram to its ARM_COMMAND frame on the pty; None: no frame."""
    x, y, z = TARGETS_M[k % 2]
    n_acks = len(bench.acks)
    msg = bench.gcs.mav.command_long_encode(
        1, ARM_COMPID, MAV_CMD_PAYLOAD_MOVE, 0, FRAME_BODY_FRD, 0, 0, 0, x, y, z
    )
    packet = msg.pack(bench.gcs.mav)
    t0 = now_s()
    bench.gcs.sock.sendto(packet, bench.gcs.dest)
    latency = None
    end = t0 + SAMPLE_TIMEOUT_S
    while now_s() < end:
        bench.wait(end)
        t = now_s()
        for cmd in bench.board.read():
            if latency is None:
                latency = t - t0
            bench.board.arrive(cmd)
        bench.timers(t)
        bench.drain_udp(t)
        if len(bench.acks) > n_acks:
            break
    return latency


@dataclass
class Relay:
    """The floor: a relay process writing UDP datagrams to a pty the bench reads."""

    master: int
    slave: int
    proc: subprocess.Popen[str]
    port: int
    decoder: BacaDecoder = field(default_factory=lambda: BacaDecoder(COMMAND_IDS))
    sock: socket.socket = field(
        default_factory=lambda: socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    )

    @classmethod
    def start(cls) -> Relay:
        master, slave, path = open_pty()
        proc, port = start_helper("--relay", path)
        return cls(master, slave, proc, port)

    def close(self) -> None:
        stop_helper(self.proc)
        self.sock.close()
        for fd in (self.master, self.slave):
            os.close(fd)


def start_helper(*args: str) -> tuple[subprocess.Popen[str], int]:
    """This script run as a floor process (``--relay PTY`` or ``--listener``); its UDP port."""
    proc = subprocess.Popen(
        [sys.executable, __file__, *args],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    return proc, int(proc.stdout.readline())


def stop_helper(proc: subprocess.Popen[str]) -> None:
    proc.kill()
    proc.wait()
    if proc.stdout is not None:
        proc.stdout.close()


def relay_sample(bench: Bench, relay: Relay, k: int) -> float | None:
    """Seconds from a datagram holding an ARM_COMMAND frame to that frame on the relay's pty."""
    frame = encode(ArmCommand(k % 0xFFFE, (512, 700 + k % 2, 300), (0, 0, 0), MagnetOp.KEEP))
    t0 = now_s()
    relay.sock.sendto(frame, ("127.0.0.1", relay.port))
    end = t0 + SAMPLE_TIMEOUT_S
    while now_s() < end:
        ready = bench.wait(end, (relay.master,))
        t = now_s()
        if relay.master in ready:
            try:
                data = os.read(relay.master, 4096)
            except BlockingIOError:
                data = b""
            if any(isinstance(m, ArmCommand) for m in relay.decoder.feed(data)):
                return t - t0
        bench.timers(t)
        bench.drain_udp(t)
        for cmd in bench.board.read():
            bench.board.arrive(cmd)
    return None


def cpu_seconds(pid: int) -> float:
    """CPU time (s) a process has used: the time its threads ran, in ns (schedstat); else utime
    + stime, whose 10 ms ticks read a 1 % process as 0 in a short window."""
    try:
        tasks = Path(f"/proc/{pid}/task").iterdir()
        return sum(int((t / "schedstat").read_text().split()[0]) for t in tasks) / 1e9
    except (OSError, ValueError, IndexError):
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def cpu_and_rss(bench: Bench, floor_pid: int, seconds: float) -> tuple[float, float, float]:
    """(controller's CPU share of one core %, the listener floor's %, controller VmRSS MB) over
    the same ``seconds`` of traffic."""
    pids = (bench.proc.pid, floor_pid)
    c0, t0 = [cpu_seconds(pid) for pid in pids], now_s()
    bench.run_for(seconds)
    c1, t1 = [cpu_seconds(pid) for pid in pids], now_s()
    rss_kb = next(
        int(line.split()[1])
        for line in Path(f"/proc/{bench.proc.pid}/status").read_text().splitlines()
        if line.startswith("VmRSS:")
    )
    ours, floor = (100.0 * (b - a) / (t1 - t0) for a, b in zip(c0, c1, strict=True))
    return ours, floor, rss_kb / 1024.0


def in_process_step(folder: Path, samples: int) -> tuple[list[float], list[float]]:
    """Seconds from the start of ``PayloadProcess.step`` to its ARM_COMMAND frame written, and
    for the whole step, for a waiting MOVE datagram, in this process (attitude streaming).

    The same code path as the live process without the wake-ups: what the controller itself
    spends between the datagram and the board frame, and then on the answers and recording.
    """
    from payload_ctrl.app.ports import Endpoints
    from payload_ctrl.app.process import PayloadProcess
    from payload_ctrl.config import load_config

    master, slave, path = open_pty()
    port = free_udp_port()
    endpoints = Endpoints(f"udpin:127.0.0.1:{port}", path, folder / "in-process")
    process = PayloadProcess(load_config(None), None, endpoints)
    board = BoardEnd(master, FirmwareConfig.for_arm().park_ticks)
    gcs = Peer(255, 190, ("127.0.0.1", port))
    autopilot = Peer(1, 1, ("127.0.0.1", port))
    written: list[float] = []
    link_send = process.board.send

    def timed_send(command: Any, now: float) -> bool:
        sent = link_send(command, now)
        written.append(now_s())
        return sent

    process.board.send = timed_send  # type: ignore[method-assign]
    to_frame: list[float] = []
    steps: list[float] = []
    boot = now_s()

    def attitude() -> None:
        ms = int((now_s() - boot) * 1000)
        autopilot.send(autopilot.mav.attitude_encode(ms, 0.03, 0.0, 0.3, 0.0, 0.0, 0.0))

    try:
        for _ in range(30):  # the board seen, the arm parked, attitude known
            autopilot.send(autopilot.mav.heartbeat_encode(2, 3, 1, 0, 4))
            attitude()
            board.status()
            time.sleep(0.005)
            process.step(time.monotonic())
            board.read()  # its INFO_REQUEST answered
        for k in range(samples):
            x, y, z = TARGETS_M[k % 2]
            attitude()
            time.sleep(0.002)
            process.step(time.monotonic())
            gcs.send(
                gcs.mav.command_long_encode(
                    1, ARM_COMPID, MAV_CMD_PAYLOAD_MOVE, 0, FRAME_BODY_FRD, 0, 0, 0, x, y, z
                )
            )
            time.sleep(0.002)
            written.clear()
            t0 = now_s()
            process.step(time.monotonic())
            t1 = now_s()
            commands = board.read()
            if commands and written:
                to_frame.append(written[0] - t0)
                steps.append(t1 - t0)
            for cmd in commands:
                board.arrive(cmd)
            for _ in range(3):  # the arrival, the ACK
                time.sleep(0.002)
                process.step(time.monotonic())
                gcs.receive()
    finally:
        process.close()
        for fd in (master, slave):
            os.close(fd)
        gcs.sock.close()
        autopilot.sock.close()
    return to_frame, steps


def percentile(values: list[float], p: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(p / 100.0 * len(s)) - 1))]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=300, help="latency samples of each")
    parser.add_argument("--window", type=float, default=5.0, help="CPU/RSS window (s)")
    parser.add_argument("--relay", metavar="PTY", help=argparse.SUPPRESS)
    parser.add_argument("--listener", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.relay:
        return relay_main(args.relay)
    if args.listener:
        return listener_main()

    with tempfile.TemporaryDirectory(prefix="bench-e2e-") as tmp:
        # the relay first: starting it blocks a moment, which would starve the controller's
        # board of STATUS and delay the bench's first HEARTBEAT
        relay = Relay.start()
        listener, listener_port = start_helper("--listener")
        try:
            bench = Bench(Path(tmp))
        except BaseException:
            relay.close()
            stop_helper(listener)
            raise
        bench.autopilot.also = ("127.0.0.1", listener_port)
        try:
            bench.run_for(15.0, lambda: bench.first_heartbeat_s is not None)
            if bench.first_heartbeat_s is None:
                print("no HEARTBEAT from the controller within 15 s", file=sys.stderr)
                return 1
            bench.run_for(5.0, lambda: bench.arm_state == dialect.PAYLOAD_ARM_STATE_PARKED)
            if bench.arm_state != dialect.PAYLOAD_ARM_STATE_PARKED:
                print(f"the arm is not PARKED (state {bench.arm_state})", file=sys.stderr)
                return 1
            ours: list[float] = []
            floor: list[float] = []
            lost = 0
            for k in range(args.samples):
                sample = controller_sample(bench, k)
                if sample is None:
                    lost += 1
                    acks = [a.to_dict() for a in bench.acks[-1:]]
                    print(f"move {k}: no board frame; ACK {acks}", file=sys.stderr)
                else:
                    ours.append(sample)
                bench.run_for(GAP_S)
                sample = relay_sample(bench, relay, k)
                if sample is None:
                    lost += 1
                else:
                    floor.append(sample)
                bench.run_for(GAP_S)
            moves_ok = sum(
                1 for a in bench.acks if a.command == MAV_CMD_PAYLOAD_MOVE and a.result == 0
            )
            cpu, cpu_floor, rss = cpu_and_rss(bench, listener.pid, args.window)
            alive = bench.proc.poll() is None
        finally:
            relay.close()
            stop_helper(listener)
            bench.close()
        to_frame, steps = in_process_step(Path(tmp), args.samples)

    p50, p99 = statistics.median(ours), percentile(ours, 99)
    f50, f99 = statistics.median(floor), percentile(floor, 99)
    print("payload-ctrl end to end (COMMAND_LONG MAV_CMD_PAYLOAD_MOVE, BODY_FRD, over UDP")
    print(f"  to the ARM_COMMAND frame on the pty; ATTITUDE {ATTITUDE_HZ:.0f} Hz, board STATUS")
    print(f"  {BOARD_STATUS_HZ:.0f} Hz, status 10 Hz, recording on; {len(ours)} samples each,")
    print(f"  {moves_ok} moves ACCEPTED, {lost} samples lost)")
    p50_x, cpu_x = p50 / f50, cpu / cpu_floor if cpu_floor > 0 else math.inf
    print(f"  latency p50 {p50_x:5.2f}x the relay floor   ({p50 * 1e6:.1f} us, relay"
          f" {f50 * 1e6:.1f} us; goal <= {LATENCY_GOAL_X:g}x)")  # fmt: skip
    print(f"  latency p99 {p99 * 1e6:8.1f} us   relay floor p99 {f99 * 1e6:7.1f} us   "
          f"ratio {p99 / f99:5.2f}x   (goal p99 < 1000 us)")  # fmt: skip
    w50, w99 = statistics.median(to_frame), percentile(to_frame, 99)
    s50 = statistics.median(steps)
    print(f"  in-process ({len(steps)} samples, no wake-ups): step start to frame written "
          f"p50 {w50 * 1e6:.1f} us, p99 {w99 * 1e6:.1f} us;")  # fmt: skip
    print(f"    the whole step (answers, recording) p50 {s50 * 1e6:.1f} us")
    print(f"  CPU {cpu_x:4.2f}x the bare listener floor   ({cpu:.2f} % of one core, listener"
          f" {cpu_floor:.2f} %; {args.window:g} s window; goal <= {CPU_GOAL_X:g}x)")  # fmt: skip
    print(f"  RSS {rss:6.1f} MB   (goal < 120 MB)")
    print(f"  start to first HEARTBEAT {bench.first_heartbeat_s:.3f} s")
    ok = p50_x <= LATENCY_GOAL_X and p99 < 1e-3 and cpu_x <= CPU_GOAL_X and rss < 120.0 and alive
    print("all goals met" if ok else "GOAL MISSED", "" if alive else "(the controller ended)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
