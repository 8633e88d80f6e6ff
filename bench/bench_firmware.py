"""Firmware figures: target datagram to the goal write on the emulated servo bus at 115200 and at
1 Mbit/s, through the host-compiled core and through the executed firmware.elf, against the wire
time of the bytes involved; the core's cycle in host instructions; the cross build's flash and RAM.

What is measured:

- **latency**: a COMMAND_LONG MAV_CMD_PAYLOAD_MOVE (BODY_FRD) datagram sent on UDP to a real
  controller process, to the moment the compiled firmware core's SYNC_WRITE of the new goals has
  reached the emulated servos (its last byte on the servo bus, in the emulator's clock, which is
  the monotonic clock). The board is ``mcu_emulator`` in this process, on a pty at the board
  baud (the controller's configuration says the same baud). The floor is the wire time of the
  bytes on the path: the 19-byte ARM_COMMAND at the board baud plus the 23-byte SYNC_WRITE at the
  servo bus's 117,647 bit/s. Above it: the controller, the pty, and the firmware finishing the
  9 ms servo poll it may be in when the command arrives (a blocking bus master), which the p99
  shows. With
  ``binary`` the firmware is ``firmware.elf`` (built for that baud) executed on the emulated
  STM32F042 (``mcu_emulator.stm32``): its own instruction time is in the figure, and the write's
  end is the chip's clock (kept on the monotonic clock by the runner).
- **core cycle**: host instructions (x86-64, cc -O2) of one ``board_step``: the periodic pass (a
  poll of three servos and a STATUS) and the worst pass (an ARM_COMMAND with its SYNC_WRITE, poll
  and STATUS, its magnet action on arrival writing the flash record into a nearly full page, the
  periodic work due too), counted by valgrind's callgrind over ``bench/core_cycle.c`` with a stub
  port. Needs ``valgrind`` on PATH (else reported as not measured).
- **flash / RAM**: of ``make -C firmware`` (needs ``arm-none-eabi-gcc``; ``make firmware``
  installs it), against the STM32F042's 32 KB / 6 KB.

Run: ``.venv/bin/python bench/bench_firmware.py [--samples 60]``.
"""

from __future__ import annotations

import argparse
import os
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
from payload_ctrl.tools.demo import free_udp_port, stop_process

ROOT = Path(__file__).resolve().parents[1]
TARGETS_M = [(0.10, 0.0, 0.23), (0.11, 0.0, 0.23)]
"""Two BODY_FRD points 1 cm apart the moves alternate between (short moves: quick samples)."""
ARM_COMMAND_BYTES = 19
SYNC_WRITE_BYTES = 23
SERVO_BPS = baud_of(16)
"""The servo bus: Baud Rate register 16, 117,647 bit/s."""
SAMPLE_TIMEOUT_S = 3.0
WARM_UP = 3
"""Moves sent and not counted first (the controller's first moves after start)."""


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


def board_at(
    baud: int, link: Path, kind: str, folder: Path
) -> tuple[EmulatedBoard, TimedPort | BinaryWrites]:
    park = FirmwareConfig.for_arm().park_ticks
    if kind == "binary":
        elf = Elf.read(build_elf(folder / f"fw-{baud}", BAUD=baud))
        model = BoardModel(
            start_ticks=park, baud_bps=float(baud), firmware_kind="binary", chip={"elf": elf}
        )
        return EmulatedBoard(link=str(link), baud=float(baud), model=model), BinaryWrites(model)
    model = BoardModel(start_ticks=park, baud_bps=float(baud))
    port = TimedPort(model.firmware_bus)
    model.firmware_bus = port
    model.firmware = NativeFirmware(model.config, port, model.epm.set_pulse_width, model.flash)
    return EmulatedBoard(link=str(link), baud=float(baud), model=model), port


def latency(baud: int, samples: int, folder: Path, kind: str) -> tuple[list[float], int]:
    """Seconds from MOVE datagram to goal write, per sample; and the samples lost."""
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
            pump(time.monotonic() + 0.01)
    finally:
        stop_process(proc)
        board.stop()
        autopilot.sock.close()
        gcs.sock.close()
    return out, lost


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
    if shutil.which("arm-none-eabi-gcc") is None:
        return "not measured (no arm-none-eabi-gcc: `make firmware` installs it)"
    done = subprocess.run(
        ["make", "-s", "-C", str(ROOT / "firmware"), f"BUILD={folder / 'fw'}"],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    return done.stdout.strip()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=60, help="latency samples per baud")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-firmware-") as tmp:
        folder = Path(tmp)
        print("target datagram -> goal write on the servo bus (ms)")
        kinds = ["native"] + (["binary"] if shutil.which("arm-none-eabi-gcc") else [])
        for kind, baud in ((k, b) for k in kinds for b in (115200, 1_000_000)):
            samples, lost = latency(baud, args.samples, folder, kind)
            floor = wire_time_s(ARM_COMMAND_BYTES, baud) + wire_time_s(SYNC_WRITE_BYTES, SERVO_BPS)
            if not samples:
                print(f"  {kind:>6} {baud:>7} baud: no sample ({lost} lost)")
                return 1
            p50, p99 = percentile(samples, 50), percentile(samples, 99)
            print(
                f"  {kind:>6} {baud:>7} baud: p50 {p50 * 1e3:6.2f}  p99 {p99 * 1e3:6.2f}  "
                f"floor (wire) {floor * 1e3:5.2f}  p50/floor {p50 / floor:4.1f}x  "
                f"({len(samples)} samples, {lost} lost)"
            )
        cycle = core_cycle(folder)
        if cycle is None:
            print("core cycle: not measured (no valgrind on PATH)")
        else:
            print(
                f"core cycle (host instructions a board_step): periodic poll + STATUS "
                f"{cycle['poll']}, worst pass {cycle['worst']}"
            )
        print(flash_and_ram(folder))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
