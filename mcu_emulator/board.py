"""The whole emulated board, stepped with simulated time: UART pacing and faults, the firmware,
the servo bus with three AX-12A, and the magnet.

The firmware is the compiled core of ``firmware/core`` (``mcu_emulator.native``), the code that
is flashed; ``firmware_kind="model"`` runs its Python model instead (the differential test's
oracle), ``firmware_kind="binary"`` the cross-built ``firmware.elf`` itself on the emulated
STM32F042 (``mcu_emulator.binary``: port and core, instruction by instruction).

``receive(data, now)`` puts companion bytes on the board's RX wire; ``step(now)`` runs everything
up to ``now`` and returns the bytes whose stop bits have left the TX pin by then. Tests drive it in
process with any clock; the pty runner drives it with the real one.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

from mcu_emulator.ax12 import Ax12
from mcu_emulator.binary import BinaryFirmware
from mcu_emulator.bus import BusPort, ServoBus
from mcu_emulator.epm import Epm
from mcu_emulator.faults import LineFaults
from mcu_emulator.firmware import FirmwareConfig, FirmwareCounters
from mcu_emulator.firmware.model import Firmware
from mcu_emulator.flash import Flash
from mcu_emulator.gravity import servo_loads
from mcu_emulator.native import NativeFirmware
from mcu_emulator.pacing import Pacer
from payload_ctrl.board.protocol import MagnetReport
from payload_ctrl.kinematics.arm import ArmModel, default_arm

FirmwareKind = Literal["native", "model", "binary"]


class BoardFirmware(Protocol):
    """What the board's peripherals need of a firmware (the compiled core or its model)."""

    @property
    def counters(self) -> FirmwareCounters: ...

    @property
    def magnet(self) -> MagnetReport: ...

    def boot(self, now: float) -> None: ...

    def receive(self, data: bytes) -> None: ...

    def step(self, now: float, tx_backlog: int = 0) -> bytes: ...

    def next_deadline(self) -> float: ...


_FIRMWARES: dict[
    str,
    Callable[[FirmwareConfig, BusPort, Callable[[float, float], None], Flash, bool], BoardFirmware],
] = {
    "native": NativeFirmware,
    "model": Firmware,
}


@dataclass(slots=True)
class BoardCounters:
    """Bytes that never reached the other side, and resets."""

    tx_lost_in_reset: int = 0
    rx_lost_in_reset: int = 0
    brownouts: int = 0
    late_jumps: int = 0
    """Times ``advance`` gave up catching up with the clock and jumped."""
    late_skipped_s: float = 0.0
    """The time those jumps skipped (s)."""


@dataclass(slots=True)
class BoardModel:
    """One board.

    Parameters
    ----------
    config:
        The firmware's compiled-in configuration.
    baud_bps:
        The companion UART's baud (bytes are paced to it both ways).
    servo_baud_bps:
        The servo bus's baud.
    start_ticks:
        Where the servo horns are at power-on (default: all at the centre, 512).
    firmware_kind:
        ``"native"``: the compiled firmware core; ``"model"``: its Python model; ``"binary"``:
        firmware.elf on the emulated chip.
    clock_error:
        The binary's chip: its internal oscillators' error (0.02 = 2 % fast).
    chip:
        The binary's chip: more options of ``mcu_emulator.stm32.Stm32`` (``hsi48_starts``,
        ``pll_locks``, ``lsi_hz``, ``strict``).
    arm:
        The arm whose masses load joints 2 and 3 (None: no gravity, ideal servos).
    """

    config: FirmwareConfig = field(default_factory=FirmwareConfig.for_arm)
    baud_bps: float = 115200.0
    servo_baud_bps: float = 115200.0
    start_ticks: tuple[int, int, int] = (512, 512, 512)
    tx_faults: LineFaults = field(default_factory=LineFaults)
    rx_faults: LineFaults = field(default_factory=LineFaults)
    counters: BoardCounters = field(default_factory=BoardCounters)
    firmware_kind: FirmwareKind = "native"
    arm: ArmModel | None = field(default_factory=default_arm)
    clock_error: float = 0.0
    chip: dict[str, Any] = field(default_factory=dict)
    servos: list[Ax12] = field(init=False)
    bus: ServoBus = field(init=False)
    epm: Epm = field(default_factory=Epm)
    flash: Flash = field(default_factory=Flash)
    firmware: BoardFirmware = field(init=False)
    tx: Pacer = field(init=False)
    rx: Pacer = field(init=False)
    firmware_bus: BusPort = field(init=False)
    """The firmware's servo UART on the bus: while a transaction runs (``free_at``), the
    firmware's main loop is blocked in it."""
    held_in_reset: bool = False
    """NRST held low (``hold_in_reset``): the STM32 does nothing."""
    _last_now: float = float("-inf")
    _input_waiting: bool = False

    def __post_init__(self) -> None:
        self.servos = [
            Ax12.installed(ident, self.servo_baud_bps, tick)
            for ident, tick in zip(self.config.servo_ids, self.start_ticks, strict=True)
        ]
        self.bus = ServoBus(self.servos, self.servo_baud_bps)
        self.tx = Pacer(self.baud_bps)
        self.rx = Pacer(self.baud_bps)
        self.firmware = self._new_firmware(brownout=False)

    def _new_firmware(self, brownout: bool) -> BoardFirmware:
        self.firmware_bus = self.bus.port()
        if self.firmware_kind == "binary":
            return BinaryFirmware(
                self.config,
                self.firmware_bus,
                self.epm.set_pulse_width,
                self.flash,
                brownout,
                companion_baud=self.baud_bps,
                clock_error=self.clock_error,
                **self.chip,
            )
        make = _FIRMWARES[self.firmware_kind]
        return make(self.config, self.firmware_bus, self.epm.set_pulse_width, self.flash, brownout)

    def servo_port(self) -> BusPort:
        """Another master's port on the servo bus (for ``--servo-bus``)."""
        return self.bus.port()

    def receive(self, data: bytes, now: float) -> None:
        """Companion bytes start arriving at ``now`` (s); the firmware sees each one when its
        stop bit has arrived."""
        self.rx.push(self.rx_faults.apply(data), now)

    def step(self, now: float) -> bytes:
        """Run the board up to ``now`` (s); returns the bytes that have left its TX pin."""
        self._last_now = max(self._last_now, now)
        if self.held_in_reset:  # the STM32 runs nothing: the servos and the magnet go on
            self.bus.step(now)
            self.epm.step(now)
            self.counters.rx_lost_in_reset += len(self.rx.pop_due(now))  # its UART is off
            return b""
        if self.arm is not None:
            s = self.servos
            loads = servo_loads(self.arm, (s[0].position, s[1].position, s[2].position))
            for servo, load in zip(s, loads, strict=True):
                servo.external_load = load
        fw = self.firmware
        if isinstance(fw, BinaryFirmware):  # it keeps its own time, byte by byte
            for t, byte in self.rx.pop_due_timed(now):
                fw.receive_at(t, bytes((byte,)))
            for t, chunk in fw.run(now):
                self.tx.push(self.tx_faults.apply(chunk), t)
            self.bus.step(now)
            self.epm.step(now)
            return self.tx.pop_due(now)
        self.bus.step(now)
        self.epm.step(now)
        sent = bytearray(self.tx.pop_due(now))  # gone by now: no longer in the firmware's ring
        arrived = self.rx.pop_due(now)
        if arrived:  # the receive DMA runs while the firmware is busy
            self.firmware.receive(arrived)
            self._input_waiting = True
        if now >= self.firmware_bus.free_at:
            out = self.firmware.step(now, self.tx.queued)
            self._input_waiting = False
            if out:  # written once the pass's bus transactions are done
                self.tx.push(self.tx_faults.apply(out), max(now, self.firmware_bus.free_at))
        sent += self.tx.pop_due(now)
        return bytes(sent)

    def _firmware_due(self) -> float:
        """When the firmware next runs: its next deadline (at once with input waiting), but not
        before its bus transaction ends."""
        if self.held_in_reset:
            return math.inf
        due = self.firmware.next_deadline()
        if isinstance(self.firmware, BinaryFirmware):
            return due
        if self._input_waiting:
            due = min(due, self._last_now)
        return max(due, self.firmware_bus.free_at)

    def advance(self, now: float, max_steps: int = 2000, late_s: float = math.inf) -> bytes:
        """``step`` through every firmware deadline and received byte up to ``now``, then at
        ``now``.

        A real-time loop that woke late still gets the bytes a board would have sent on time
        (the pacer keeps their wire times), instead of a gap on the wire. Beyond ``max_steps``
        deadlines the model jumps to ``now`` (counted in ``counters.late_jumps``); so does the
        executed binary when its chip is more than ``late_s`` (s) behind ``now`` (the emulation
        starved of CPU: running every instruction of the lost time would only fall further
        behind), after the pass it is in (``BinaryFirmware.catch_up``).
        """
        out = bytearray()
        if isinstance(self.firmware, BinaryFirmware) and late_s < math.inf:
            skipped = self.firmware.catch_up(now, late_s)
            if skipped > 0.0:
                self.counters.late_jumps += 1
                self.counters.late_skipped_s += skipped
        for _ in range(max_steps):
            due = min(self._firmware_due(), self.rx.next_due())  # a byte in: the DMA takes it
            if not self._last_now < due < now:
                break
            out += self.step(due)
        else:
            self.counters.late_jumps += 1
        out += self.step(now)
        return bytes(out)

    def next_deadline(self) -> float:
        """The next time (s) something happens without new input."""
        return min(self._firmware_due(), self.tx.next_due(), self.rx.next_due())

    def brownout(self, now: float, boot: bool = True) -> None:
        """A supply dip resets the STM32 at ``now`` (s): RAM and the UART queues are lost; flash,
        the servos (on their own 12 V) and the magnet (a permanent magnet) are not. ``boot``:
        it starts again at once (else at its first step)."""
        self.counters.brownouts += 1
        self.counters.tx_lost_in_reset += self.tx.clear()
        self.counters.rx_lost_in_reset += self.rx.clear()
        self.epm.set_pulse_width(0.0, now)
        self.bus.silence(self.firmware_bus, now)
        self.firmware = self._new_firmware(brownout=True)
        if boot:
            self.firmware.boot(now)

    def hold_in_reset(self, held: bool, now: float) -> None:
        """NRST held low from ``now`` (s; an ST-LINK, a jumper), or let go: held, the STM32 runs
        nothing and leaves the servo bus to another master (a tool on ``--servo-bus``); let go,
        it boots (a reset that was not a power-on)."""
        if held != self.held_in_reset:
            self.brownout(now, boot=not held)
            self.held_in_reset = held

    @property
    def latency_s(self) -> float:
        """The delay fault: extra seconds on every byte the board sends."""
        return self.tx.latency_s

    @latency_s.setter
    def latency_s(self, value: float) -> None:
        if not 0.0 <= value < 10.0:
            raise ValueError(f"latency {value} s: need 0..10 s")
        self.tx.latency_s = value
