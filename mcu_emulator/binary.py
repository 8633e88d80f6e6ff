"""The flashed binary as the emulated board's firmware: ``firmware/build/firmware.elf``, cross-built
by ``make firmware``, executed on the emulated STM32F042 (``mcu_emulator.stm32``).

``BinaryFirmware`` has the interface of the host-compiled core (``mcu_emulator.native``) so that
``BoardModel(firmware_kind="binary")`` and ``python -m mcu_emulator --firmware binary`` run it,
and a timed one besides: the board gives it each companion byte at the time its stop bit arrives
(``receive_at``) and takes back each byte at the time it starts on the TX pin (``run``). A
watchdog reset restarts the chip at once (flash, servos and magnet kept).
"""

from __future__ import annotations

import ctypes
import functools
import math
import os
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mcu_emulator.bus import BusPort
from mcu_emulator.firmware import FirmwareConfig, FirmwareCounters
from mcu_emulator.flash import Flash
from mcu_emulator.native import Counters
from mcu_emulator.stm32 import RETURN_MAGIC, Elf, Stm32
from payload_ctrl.board.protocol import MagnetReport

FIRMWARE_DIR = Path(__file__).resolve().parents[1] / "firmware"
DEFAULT_ELF = FIRMWARE_DIR / "build" / "firmware.elf"


def build_elf(build_dir: Path, **make_vars: object) -> Path:
    """Cross-build the firmware into ``build_dir`` (``make -C firmware BUILD=...``, e.g.
    ``BAUD=1000000``); returns the ELF's path."""
    args = [f"{k}={v}" for k, v in make_vars.items()]
    done = subprocess.run(
        ["make", "-s", "-C", str(FIRMWARE_DIR), f"BUILD={build_dir}", *args],
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        raise RuntimeError(f"the firmware's cross build failed:\n{done.stdout}{done.stderr}")
    return build_dir / "firmware.elf"


@functools.cache
def _elf(path: Path, mtime_ns: int) -> Elf:
    return Elf.read(path)


def load_elf(path: Path | None = None) -> Elf:
    """The ELF at ``path`` (default ``$PAYLOAD_CTRL_FIRMWARE_ELF`` or firmware/build/)."""
    p = path or Path(os.environ.get("PAYLOAD_CTRL_FIRMWARE_ELF", DEFAULT_ELF))
    if not p.exists():
        raise RuntimeError(f"no firmware binary at {p}: `make firmware` cross-builds it")
    return _elf(p, p.stat().st_mtime_ns)


class BinaryFirmware:
    """firmware.elf on the emulated chip; a reset is a new instance over the same flash, bus and
    PWM (``BoardModel.brownout``), a watchdog reset restarts the chip inside it."""

    def __init__(
        self,
        config: FirmwareConfig,
        bus: BusPort,
        set_pwm_us: Callable[[float, float], None],
        flash: Flash,
        brownout: bool = False,
        *,
        elf: Elf | None = None,
        companion_baud: float = 115200.0,
        **chip: Any,
    ) -> None:
        self.config = config
        self.bus = bus
        self.flash = flash
        self.set_pwm_us = set_pwm_us
        self.elf = elf or load_elf()
        self.companion_baud = companion_baud
        self.chip_options = chip
        self.power_on = not brownout
        self.chip: Stm32 | None = None
        self.resets: list[tuple[float, str]] = []
        """Resets the chip made itself (time, cause: the watchdog)."""
        self.passes = 0
        self._rx: list[tuple[float | None, int]] = []

    # ------------------------------------------------------------ the chip

    def _new_chip(self, now: float) -> Stm32:
        return Stm32(
            self.elf,
            self.bus,
            self.set_pwm_us,
            self.flash,
            companion_baud=self.companion_baud,
            power_on=self.power_on,
            now=now,
            **self.chip_options,
        )

    def boot(self, now: float) -> None:
        """Power-on or reset at ``now`` (s): the chip starts at its reset vector."""
        self.chip = self._new_chip(now)

    def _chip(self, now: float) -> Stm32:
        if self.chip is None:
            self.boot(now)
        assert self.chip is not None
        return self.chip

    # ------------------------------------------------------------ timed I/O

    def receive_at(self, t: float, data: bytes) -> None:
        """Companion bytes whose stop bits arrive at ``t`` (s)."""
        self._rx += [(t, b) for b in data]

    def run(self, now: float) -> list[tuple[float, bytes]]:
        """Execute up to ``now`` (s); the bytes that started on the TX pin, with their start."""
        chip = self._chip(now)
        out: list[tuple[float, bytes]] = []
        while True:
            for t, b in self._rx:
                chip.receive_companion(now if t is None else t, b)
            self._rx.clear()
            chip.run(now)
            out += [(t, bytes((b,))) for t, b in chip.take_companion_tx(now)]
            if chip.reset_requested is None:
                return out
            at = chip.t
            self.resets.append((at, chip.reset_requested))
            self.power_on = False
            self.set_pwm_us(0.0, at)  # the timer's output stops with the reset
            chip = self.chip = self._new_chip(at)

    def catch_up(self, now: float, late_s: float) -> float:
        """When the chip's time is more than ``late_s`` behind ``now`` (s; the emulation was
        starved of CPU): finish the pass it is in, then skip to ``now`` (``Stm32.halt_until``).
        Returns the time skipped (s), 0 when it kept up."""
        chip = self.chip
        if chip is None or chip.t >= now - late_s:
            return 0.0
        self.run_to_pass_end(now)
        return 0.0 if self.chip is None else self.chip.halt_until(now)

    def run_to_pass_end(self, now: float) -> None:
        """Execute until the main loop is between two passes (or ``now``)."""
        chip = self._chip(now)
        for t, b in self._rx:
            chip.receive_companion(now if t is None else t, b)
        self._rx.clear()
        chip.run(now, to_pass_end=True)

    # ------------------------------------------------------------ the BoardFirmware interface

    def receive(self, data: bytes) -> None:
        """Bytes that arrived by the next step's time."""
        self._rx += [(None, b) for b in data]

    def step(self, now: float, tx_backlog: int = 0) -> bytes:
        """Run up to ``now`` (s); the bytes it started sending (the chip paces its own UART: the
        backlog is its own TX ring, not an argument)."""
        return b"".join(chunk for _, chunk in self.run(now))

    def next_deadline(self) -> float:
        """When the chip next has something to do: now while it runs a pass, else when its
        idle main loop next wakes."""
        if self.chip is None:
            return -math.inf
        chip = self.chip
        times = [chip.idle_until if chip.idle_until > chip.t else chip.t]
        times += [t for t, _ in chip.companion_uart.tx[:1]]
        times += [t for t, _ in chip.tim.pwm_pending][:1]
        return min(times)

    def _board(self) -> tuple[Counters, int]:
        chip = self._chip(0.0)
        scratch = RETURN_MAGIC - 0x80
        board = chip.sym["board"]
        chip.call("board_info", board, scratch, scratch + 0x40)
        raw = chip.read_ram(scratch, ctypes.sizeof(Counters))
        counters = Counters.from_buffer_copy(raw)
        return counters, chip.read_ram(scratch + 0x40, 1)[0]

    @property
    def counters(self) -> FirmwareCounters:
        """The firmware's counters, read out of its RAM."""
        return self._board()[0].counted()

    @property
    def magnet(self) -> MagnetReport:
        """The magnet as the firmware believes it."""
        return MagnetReport(self._board()[1])
