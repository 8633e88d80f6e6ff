"""Firmware figures: target datagram to the goal write on the emulated servo bus at 115200 and at
1 Mbit/s, through the host-compiled core and through the executed firmware.elf, against the wire
time of the bytes involved; the firmware's own share of it; the executed binary's speed; the
core's cycle in host instructions; the cross build's flash and RAM.

What is measured:

- **the firmware's share**: in this process, in simulated time (no host scheduling), from an
  ARM_COMMAND's first byte on the board's RX wire to its SYNC_WRITE's last byte on the servo
  bus, each command at a random phase of the board's 20 ms servo poll (seeded). The floor is the
  wire time of those bytes: the 19-byte ARM_COMMAND at the board baud plus the 23-byte
  SYNC_WRITE at the servo bus's 117,647 bit/s. Above it: the servo read the firmware is in when
  the command arrives (the poll reads one servo a main-loop pass: 2.8 ms, 3.6 ms for the one
  from Torque Enable on), which the p99 and the max show.
- **latency**: a COMMAND_LONG MAV_CMD_PAYLOAD_MOVE (BODY_FRD) datagram sent on UDP to a real
  controller process, to the moment the firmware's SYNC_WRITE of the new goals has reached the
  emulated servos (its last byte on the servo bus, in the emulator's clock, which is the
  monotonic clock). The board is ``mcu_emulator`` in this process, on a pty at the board baud
  (the controller's configuration says the same baud); the floor is the one above. Above it as
  well: the controller, the pty and the host's scheduling of both processes. Each MOVE is sent
  at a random phase of the poll (a uniform delay of 10..30 ms after the previous one's final
  ACK, seeded), as commands arrive in flight: a fixed delay would land every sample at one phase
  of the poll and measure one wait only. With ``binary`` the firmware is ``firmware.elf`` (built
  for that baud) executed on the emulated STM32F042 (``mcu_emulator.stm32``): its own
  instruction time is in the figure, and the write's end is the chip's clock; the emulation
  needs about half a core, and where the machine does not give it that, it skips to the clock
  (counted: late jumps), a command arriving meanwhile waiting for the skip's end.
- **binary speed**: the executed binary in this process, stepped every 2 ms of simulated time,
  at rest and while moving and switching the magnet: instructions a main-loop pass and a
  simulated second, and this process's CPU seconds per simulated second.
- **core cycle**: host instructions (x86-64, cc -O2) of the periodic work (a poll of three
  servos, one a ``board_step`` pass, and a STATUS) and of the worst pass (an ARM_COMMAND with its
  SYNC_WRITE, poll and STATUS, its magnet action on arrival writing the flash record into a
  nearly full page, the periodic work due too), counted by valgrind's callgrind over
  ``bench/core_cycle.c`` with a stub port. Needs ``valgrind`` on PATH (else reported as not
  measured).
- **flash / RAM**: of ``make -C firmware`` (needs ``arm-none-eabi-gcc``; ``make firmware``
  installs it), against the STM32F042's 32 KB / 6 KB.

Run: ``.venv/bin/python bench/bench_firmware.py [--samples 200] [--kinds native,binary]
[--bauds 115200,1000000] [--seed 1]``.
"""

from __future__ import annotations

import argparse
import os
import random
import re
import select
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench_e2e import ARM_COMPID, FRAME_BODY_FRD, MAV_CMD_PAYLOAD_MOVE, Peer, percentile

from mavlink_defs.generated import payload_ctrl as dialect
from mcu_emulator.ax12 import baud_of
from mcu_emulator.binary import BinaryFirmware, build_elf
from mcu_emulator.board import BoardModel
from mcu_emulator.bus import Answer, BusPort, wire_time_s
from mcu_emulator.dynamixel import BROADCAST_ID, Instruction
from mcu_emulator.firmware import FirmwareConfig
from mcu_emulator.native import CORE_DIR, SOURCES, NativeFirmware
from mcu_emulator.runner import EmulatedBoard
from mcu_emulator.stm32 import Elf
from payload_ctrl.board.framing import encode
from payload_ctrl.board.protocol import ArmCommand, MagnetOp
from payload_ctrl.tools.demo import free_udp_port, stop_process

ROOT = Path(__file__).resolve().parents[1]
TARGETS_M = [(0.10, 0.0, 0.23), (0.11, 0.0, 0.23)]
"""Two BODY_FRD points 1 cm apart the moves alternate between (short moves: quick samples)."""
ARM_COMMAND_BYTES = 19
SYNC_WRITE_BYTES = 23
SERVO_BPS = baud_of(16)
"""The servo bus: Baud Rate register 16, 117,647 bit/s."""
CROSS_CC = "arm-none-eabi-gcc"
SAMPLE_TIMEOUT_S = 3.0
WARM_UP = 3
"""Moves sent and not counted first (the controller's first moves after start)."""
PHASE_S = (0.010, 0.030)
"""The pause after a final ACK before the next MOVE (s): uniform over a whole 20 ms poll period
beyond the 10 ms the controller's ACK path needs, so the samples see every phase of the poll."""


class TimedPort(BusPort):
    """The firmware's bus master, noting when each SYNC_WRITE's last byte reached the servos."""

    writes: list[float]

    def __init__(self, port: BusPort) -> None:
        super().__init__(port.bus, port.baud_bps)
        self.writes = []

    def exchange(self, data: bytes, now: float, expect: int = 0, timeout_s: float = 0.0) -> Answer:
        answer = super().exchange(data, now, expect, timeout_s)
        if len(data) > 4 and data[2] == BROADCAST_ID and data[4] == Instruction.SYNC_WRITE:
            self.writes.append(answer.end)
        return answer


class BinaryWrites:
    """The SYNC_WRITEs the executed binary sent: when each one's last byte left the pin (moved
    out of the chip's bounded log as they are read)."""

    def __init__(self, model: BoardModel) -> None:
        self.model = model
        self._writes: list[float] = []

    @property
    def writes(self) -> list[float]:
        fw = self.model.firmware
        if isinstance(fw, BinaryFirmware) and fw.chip is not None:
            chip = fw.chip
            rate = chip.sysclk / chip.register(0x4001_380C)
            while chip.servo_log:
                t, data = chip.servo_log.popleft()
                if len(data) > 4 and data[2] == BROADCAST_ID and data[4] == Instruction.SYNC_WRITE:
                    self._writes.append(t + len(data) * 10 / rate)
        return self._writes


def board_model(baud: int, kind: str, folder: Path) -> tuple[BoardModel, TimedPort | BinaryWrites]:
    """A board with the firmware ``kind`` (native, binary) at ``baud``, and its goal writes."""
    park = FirmwareConfig.for_arm().park_ticks
    if kind == "binary":
        elf = Elf.read(build_elf(folder / f"fw-{baud}", BAUD=baud))
        model = BoardModel(
            start_ticks=park, baud_bps=float(baud), firmware_kind="binary", chip={"elf": elf}
        )
        return model, BinaryWrites(model)
    model = BoardModel(start_ticks=park, baud_bps=float(baud))
    port = TimedPort(model.firmware_bus)
    model.firmware_bus = port
    model.firmware = NativeFirmware(model.config, port, model.epm.set_pulse_width, model.flash)
    return model, port


def board_at(
    baud: int, link: Path, kind: str, folder: Path
) -> tuple[EmulatedBoard, TimedPort | BinaryWrites]:
    model, writes = board_model(baud, kind, folder)
    return EmulatedBoard(link=str(link), baud=float(baud), model=model), writes


def board_share(
    baud: int, samples: int, folder: Path, kind: str, rng: random.Random
) -> list[float]:
    """The firmware's share, in process and simulated time (no host scheduling): seconds from
    an ARM_COMMAND's first byte on the board's RX wire to its SYNC_WRITE's last byte on the
    servo bus, each command at a random phase of the poll."""
    model, timed = board_model(baud, kind, folder)
    park = FirmwareConfig.for_arm().park_ticks
    near = (park[0] + 20, park[1], park[2])
    model.step(0.0)
    t = 1.0
    model.advance(t)
    out = []
    for k in range(samples):
        t += 0.05 + rng.uniform(0.0, 0.020)  # 50 ms to settle, then any phase of the poll
        model.advance(t)
        n = len(timed.writes)
        model.receive(encode(ArmCommand(k + 1, (near, park)[k % 2], (0, 0, 0))), t)
        model.advance(t + 0.05)
        out.append(timed.writes[n] - t)
    return out


def latency(
    baud: int, samples: int, folder: Path, kind: str, rng: random.Random
) -> tuple[list[float], int, str]:
    """Seconds from MOVE datagram to goal write, per sample, each sent at a random phase of the
    board's poll (``PHASE_S``); the samples lost; and, for the binary, the times its emulation
    fell behind the clock and skipped to it (``BoardModel.advance``: a command arriving in a
    skip waits for its end, so the figures then hold the machine's load too)."""
    board, timed = board_at(baud, folder / f"arm-{baud}-{kind}", kind, folder)
    board.start()
    config = folder / f"board-{baud}-{kind}.toml"
    config.write_text(f"[board]\nbaud = {baud}\n")
    port = free_udp_port()
    autopilot = Peer(1, 1, ("127.0.0.1", port))
    gcs = Peer(255, 190, ("127.0.0.1", port))
    proc = subprocess.Popen(
        [
            sys.executable, "-m", "payload_ctrl.cli", "run",
            "--mavlink", f"udpin:127.0.0.1:{port}",
            "--board", board.path,
            "--config", str(config),
            "--log", "",
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=open(folder / f"controller-{baud}-{kind}.stderr", "w"),  # noqa: SIM115 - lives with it
    )  # fmt: skip
    state: dict[str, Any] = {"arm": None, "acks": 0, "heard": False}
    boot = time.monotonic()
    next_hb = next_att = boot

    def pump(until: float) -> None:
        nonlocal next_hb, next_att
        while True:
            t = time.monotonic()
            if t >= next_hb:
                next_hb = t + (1.0 if state["heard"] else 0.01)
                autopilot.send(autopilot.mav.heartbeat_encode(2, 3, 1, 0, 4))
            if t >= next_att:
                next_att = t + 0.01
                ms = int((t - boot) * 1000)
                autopilot.send(autopilot.mav.attitude_encode(ms, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0))
            for peer in (autopilot, gcs):
                for msg in peer.receive():
                    kind = msg.get_type()
                    if kind == "HEARTBEAT" and msg.get_srcComponent() == ARM_COMPID:
                        state["heard"] = True
                    elif kind == "PAYLOAD_ARM_STATUS":
                        state["arm"] = msg.arm_state
                    elif kind == "COMMAND_ACK" and peer is gcs and msg.result != 5:
                        state["acks"] += 1
            if t >= until:
                return
            fds = [autopilot.sock.fileno(), gcs.sock.fileno()]
            select.select(fds, [], [], max(0.0, min(until, next_hb, next_att) - t))

    out: list[float] = []
    lost = 0
    try:
        end = time.monotonic() + 20.0
        while state["arm"] != dialect.PAYLOAD_ARM_STATE_PARKED and time.monotonic() < end:
            pump(time.monotonic() + 0.05)
        if state["arm"] != dialect.PAYLOAD_ARM_STATE_PARKED:
            raise RuntimeError(f"{baud} baud: the arm never reported PARKED")
        pump(time.monotonic() + 1.0)  # the board's boot park over (a command then is BUSY)
        for k in range(-WARM_UP, samples):
            x, y, z = TARGETS_M[k % 2]  # k < 0: warm-up
            acks, writes = state["acks"], len(timed.writes)
            msg = gcs.mav.command_long_encode(
                1, ARM_COMPID, MAV_CMD_PAYLOAD_MOVE, 0, FRAME_BODY_FRD, 0, 0, 0, x, y, z
            )
            t0 = time.monotonic()
            gcs.sock.sendto(msg.pack(gcs.mav), gcs.dest)
            deadline = t0 + SAMPLE_TIMEOUT_S
            while time.monotonic() < deadline and state["acks"] == acks:
                pump(time.monotonic() + 0.002)
            with board.lock:  # the emulated chip may lag: a write before t0 is an older one's
                new = [t for t in timed.writes[writes:] if t >= t0]
            if k < 0:
                pass
            elif new:
                out.append(new[0] - t0)
            else:
                lost += 1
            pump(time.monotonic() + rng.uniform(*PHASE_S))
    finally:
        stop_process(proc)
        board.stop()
        autopilot.sock.close()
        gcs.sock.close()
    c = board.model.counters
    note = f", {c.late_jumps} late jumps ({c.late_skipped_s:.2f} s)" if kind == "binary" else ""
    return out, lost, note


def binary_speed(folder: Path, seconds: float = 5.0) -> dict[str, tuple[float, float, float]]:
    """The executed binary in process, stepped every 2 ms of simulated time: per scenario
    (``rest``: periodic polls and STATUS; ``moving``: an ARM_COMMAND every 0.25 s, the magnet
    grabbed and released in turn), its instructions per main-loop pass, per simulated second,
    and the CPU seconds this process spent per simulated second (1.0: one core in real time)."""
    elf = Elf.read(build_elf(folder / "fw-speed"))
    result = {}
    for scenario in ("rest", "moving"):
        model = BoardModel(start_ticks=FirmwareConfig.for_arm().park_ticks, firmware_kind="binary",
                           chip={"elf": elf})  # fmt: skip
        fw = model.firmware
        assert isinstance(fw, BinaryFirmware)
        now = 0.0
        while now < 1.0:  # boot and park first
            now += 0.002
            model.step(now)
        assert fw.chip is not None
        chip = fw.chip
        n0, p0, cpu0 = chip.instructions, chip.passes, time.process_time()
        end, k = now + seconds, 0
        while now < end:
            if scenario == "moving" and now >= 1.0 + 0.25 * k:
                k += 1
                x = (500, 600)[k % 2]
                op = (MagnetOp.GRAB, MagnetOp.RELEASE)[(k // 8) % 2] if k % 8 == 0 else 0
                model.receive(encode(ArmCommand(k, (x, 700, 300), (0, 0, 0), MagnetOp(op))), now)
            now += 0.002
            model.step(now)
        n, p = chip.instructions - n0, chip.passes - p0
        result[scenario] = (n / p, n / seconds, (time.process_time() - cpu0) / seconds)
    return result


def figures(samples: list[float], floor: float) -> str:
    """p50, p99 and max (ms) beside the floor."""
    p50, p99 = percentile(samples, 50), percentile(samples, 99)
    return (
        f"p50 {p50 * 1e3:6.2f}  p99 {p99 * 1e3:6.2f}  max {max(samples) * 1e3:6.2f}  "
        f"floor (wire) {floor * 1e3:5.2f}  p50/floor {p50 / floor:4.1f}x"
    )


def core_cycle(folder: Path) -> dict[str, int] | None:
    """Host instructions of one board_step, per scenario; None without valgrind."""
    if shutil.which("valgrind") is None:
        return None
    exe = folder / "core_cycle"
    cc = os.environ.get("CC", "cc")
    sources = [str(CORE_DIR / s) for s in SOURCES]
    subprocess.run(
        [cc, "-std=c11", "-O2", f"-I{CORE_DIR}", str(ROOT / "bench" / "core_cycle.c"), *sources,
         "-o", str(exe)],
        check=True,
    )  # fmt: skip
    n = 100
    result = {}
    for scenario in ("poll", "worst"):
        out = folder / f"callgrind-{scenario}.out"
        subprocess.run(
            ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
             "--toggle-collect=board_step", str(exe), scenario, str(n)],
            check=True, capture_output=True,
        )  # fmt: skip
        total = re.search(r"^summary: (\d+)", out.read_text(), re.M)
        assert total is not None
        result[scenario] = int(total.group(1)) // n
    return result


def flash_and_ram(folder: Path) -> str:
    if shutil.which(CROSS_CC) is None:
        return "not measured (no arm-none-eabi-gcc: `make firmware` installs it)"
    done = subprocess.run(
        ["make", "-s", "-C", str(ROOT / "firmware"), f"BUILD={folder / 'fw'}"],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    return done.stdout.strip()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=200, help="latency samples per baud")
    parser.add_argument("--kinds", default="native,binary", help="firmwares: native, binary")
    parser.add_argument("--bauds", default="115200,1000000", help="companion bauds")
    parser.add_argument("--seed", type=int, default=1, help="the phase's random seed")
    parser.add_argument(
        "--no-cycle", action="store_true", help="skip the core cycle and the cross build"
    )
    args = parser.parse_args(argv)
    rng = random.Random(args.seed)
    bauds = [int(b) for b in args.bauds.split(",")]
    with tempfile.TemporaryDirectory(prefix="bench-firmware-") as tmp:
        folder = Path(tmp)
        kinds = [k for k in args.kinds.split(",") if k != "binary" or shutil.which(CROSS_CC)]
        print("the firmware's share: ARM_COMMAND's first byte -> goal write (ms, simulated time)")
        for kind, baud in ((k, b) for k in kinds for b in bauds):
            n = (10 if kind == "native" else 2) * args.samples  # the binary: 30x the time
            share = board_share(baud, n, folder, kind, rng)
            floor = wire_time_s(ARM_COMMAND_BYTES, baud) + wire_time_s(SYNC_WRITE_BYTES, SERVO_BPS)
            print(f"  {kind:>6} {baud:>7} baud: {figures(share, floor)}  ({len(share)} samples)")
        print("target datagram -> goal write on the servo bus (ms)")
        for kind, baud in ((k, b) for k in kinds for b in bauds):
            samples, lost, note = latency(baud, args.samples, folder, kind, rng)
            floor = wire_time_s(ARM_COMMAND_BYTES, baud) + wire_time_s(SYNC_WRITE_BYTES, SERVO_BPS)
            if not samples:
                print(f"  {kind:>6} {baud:>7} baud: no sample ({lost} lost)")
                return 1
            print(
                f"  {kind:>6} {baud:>7} baud: {figures(samples, floor)}  "
                f"({len(samples)} samples, {lost} lost{note})"
            )
        if args.no_cycle:
            return 0
        if "binary" in kinds:
            speed = binary_speed(folder)
            for scenario, (per_pass, per_s, cores) in speed.items():
                print(
                    f"binary in the emulator, {scenario:>6}: {per_pass:6.0f} instructions a pass, "
                    f"{per_s:9,.0f} a simulated second (48 MHz: 32,000,000); "
                    f"{cores:4.2f} of a core in real time ({1 / cores:4.1f}x real time)"
                )
        cycle = core_cycle(folder)
        if cycle is None:
            print("core cycle: not measured (no valgrind on PATH)")
        else:
            print(
                f"core cycle (host instructions): periodic poll (three passes) + STATUS "
                f"{cycle['poll']}, worst pass {cycle['worst']}"
            )
        print(flash_and_ram(folder))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
