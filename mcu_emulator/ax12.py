"""An AX-12A servo: the e-Manual control table, Protocol 1.0 answers and joint-mode motion.

Stepped with simulated time: ``handle(packet, now)`` answers one instruction packet addressed to
it (or broadcast); ``step(now)`` moves the horn toward Goal Position at Moving Speed
(0.111 RPM a unit, capped at the 59 RPM no-load speed; 0 = that maximum), in whole 0.29-degree
ticks. Load and temperature are a plain model (documented in docs/board-protocol.md), not physics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

from mcu_emulator.dynamixel import BROADCAST_ID, MAX_ID, ErrorBit, Instruction, Packet
from mcu_emulator.dynamixel import encode_packet as _encode

MODEL_NUMBER = 12
FIRMWARE_VERSION = 24
SPEED_UNIT_RPM = 0.111
NO_LOAD_RPM = 59.0
TICK_DEG = 300.0 / 1023.0
TABLE_SIZE = 50


class Addr(IntEnum):
    """Control table addresses (AX-12A e-Manual); two-byte items are little-endian."""

    MODEL_NUMBER = 0
    FIRMWARE_VERSION = 2
    ID = 3
    BAUD_RATE = 4
    RETURN_DELAY_TIME = 5
    CW_ANGLE_LIMIT = 6
    CCW_ANGLE_LIMIT = 8
    TEMPERATURE_LIMIT = 11
    MIN_VOLTAGE_LIMIT = 12
    MAX_VOLTAGE_LIMIT = 13
    MAX_TORQUE = 14
    STATUS_RETURN_LEVEL = 16
    ALARM_LED = 17
    SHUTDOWN = 18
    TORQUE_ENABLE = 24
    LED = 25
    CW_COMPLIANCE_MARGIN = 26
    CCW_COMPLIANCE_MARGIN = 27
    CW_COMPLIANCE_SLOPE = 28
    CCW_COMPLIANCE_SLOPE = 29
    GOAL_POSITION = 30
    MOVING_SPEED = 32
    TORQUE_LIMIT = 34
    PRESENT_POSITION = 36
    PRESENT_SPEED = 38
    PRESENT_LOAD = 40
    PRESENT_VOLTAGE = 42
    PRESENT_TEMPERATURE = 43
    REGISTERED = 44
    MOVING = 46
    LOCK = 47
    PUNCH = 48


# (address, size, default, max) for every writable item; the rest of the table is read-only.
_WRITABLE: dict[int, tuple[int, int, int]] = {
    Addr.ID: (1, 1, MAX_ID),
    Addr.BAUD_RATE: (1, 1, 254),
    Addr.RETURN_DELAY_TIME: (1, 250, 254),
    Addr.CW_ANGLE_LIMIT: (2, 0, 1023),
    Addr.CCW_ANGLE_LIMIT: (2, 1023, 1023),
    Addr.TEMPERATURE_LIMIT: (1, 70, 99),
    Addr.MIN_VOLTAGE_LIMIT: (1, 60, 250),
    Addr.MAX_VOLTAGE_LIMIT: (1, 140, 250),
    Addr.MAX_TORQUE: (2, 1023, 1023),
    Addr.STATUS_RETURN_LEVEL: (1, 2, 2),
    Addr.ALARM_LED: (1, 36, 127),
    Addr.SHUTDOWN: (1, 36, 127),
    Addr.TORQUE_ENABLE: (1, 0, 1),
    Addr.LED: (1, 0, 1),
    Addr.CW_COMPLIANCE_MARGIN: (1, 1, 255),
    Addr.CCW_COMPLIANCE_MARGIN: (1, 1, 255),
    Addr.CW_COMPLIANCE_SLOPE: (1, 32, 254),
    Addr.CCW_COMPLIANCE_SLOPE: (1, 32, 254),
    Addr.GOAL_POSITION: (2, 512, 1023),
    Addr.MOVING_SPEED: (2, 0, 1023),
    Addr.TORQUE_LIMIT: (2, 1023, 1023),
    Addr.LOCK: (1, 0, 1),
    Addr.PUNCH: (2, 32, 1023),
}
_EEPROM_END = 24
"""Addresses below this are EEPROM: kept through a power cycle, locked when Lock = 1."""


def baud_of(register: int) -> float:
    """Bits per second for a Baud Rate register value: 2,000,000 / (value + 1)."""
    return 2_000_000.0 / (register + 1)


def baud_register(bps: float) -> int:
    """The Baud Rate register value nearest to ``bps`` (115200 -> 16: 117,647 bps, 2.1 % fast)."""
    return max(0, min(254, round(2_000_000.0 / bps) - 1))


def factory_table() -> bytearray:
    """The control table as shipped (id 1, 1 Mbps)."""
    t = bytearray(TABLE_SIZE)
    t[Addr.MODEL_NUMBER : Addr.MODEL_NUMBER + 2] = MODEL_NUMBER.to_bytes(2, "little")
    t[Addr.FIRMWARE_VERSION] = FIRMWARE_VERSION
    for addr, (size, default, _hi) in _WRITABLE.items():
        t[addr : addr + size] = default.to_bytes(size, "little")
    t[Addr.PRESENT_POSITION : Addr.PRESENT_POSITION + 2] = (512).to_bytes(2, "little")
    t[Addr.PRESENT_VOLTAGE] = 120
    t[Addr.PRESENT_TEMPERATURE] = 32
    return t


@dataclass(slots=True)
class Ax12:
    """One AX-12A.

    Attributes
    ----------
    table:
        The control table (RAM and EEPROM), bytes 0..49.
    position:
        Horn position in ticks (float inside; Present Position is the whole tick).
    silent:
        Fault: the servo hears nothing and answers nothing (unplugged, dead).
    stalled:
        Fault: the horn is blocked; it holds its position and the load rises to full scale.
    overload:
        Fault: the servo reports the overload error and drops its torque (Shutdown bit 5).
    """

    table: bytearray = field(default_factory=factory_table)
    position: float = 512.0
    silent: bool = False
    stalled: bool = False
    overload: bool = False
    _registered: tuple[int, bytes] | None = None
    _last_step: float | None = None
    _velocity_ticks_s: float = 0.0

    @classmethod
    def installed(cls, ident: int, baud_bps: float, position_ticks: float = 512.0) -> Ax12:
        """A servo set up for the board: its id and bus baud written, horn at ``position``."""
        servo = cls(position=position_ticks)
        servo.table[Addr.ID] = ident
        servo.table[Addr.BAUD_RATE] = baud_register(baud_bps)
        servo._set(Addr.PRESENT_POSITION, round(position_ticks), 2)
        servo._set(Addr.GOAL_POSITION, round(position_ticks), 2)
        return servo

    # ------------------------------------------------------------ table access

    @property
    def ident(self) -> int:
        return self.table[Addr.ID]

    def get(self, addr: int, size: int = 1) -> int:
        """An item of the control table (two-byte items little-endian)."""
        return int.from_bytes(self.table[addr : addr + size], "little")

    def _set(self, addr: int, value: int, size: int = 1) -> None:
        self.table[addr : addr + size] = value.to_bytes(size, "little")

    def hears(self, bus_baud_bps: float) -> bool:
        """Whether this servo can read a bus at ``bus_baud_bps`` (within 3 % of its own baud)."""
        own = baud_of(self.table[Addr.BAUD_RATE])
        return not self.silent and abs(own - bus_baud_bps) / bus_baud_bps <= 0.03

    def error_bits(self) -> ErrorBit:
        """The standing error bits (voltage, temperature, overload)."""
        err = ErrorBit.NONE
        volt = self.table[Addr.PRESENT_VOLTAGE]
        if not self.table[Addr.MIN_VOLTAGE_LIMIT] <= volt <= self.table[Addr.MAX_VOLTAGE_LIMIT]:
            err |= ErrorBit.INPUT_VOLTAGE
        if self.table[Addr.PRESENT_TEMPERATURE] > self.table[Addr.TEMPERATURE_LIMIT]:
            err |= ErrorBit.OVERHEATING
        if self.overload:
            err |= ErrorBit.OVERLOAD
        return err

    # ------------------------------------------------------------ instructions

    def handle(self, packet: Packet, now: float) -> bytes:
        """Answer one packet heard on the bus; ``b""`` when it is not ours or needs no answer."""
        ident = self.ident
        if packet.ident not in (ident, BROADCAST_ID):
            return b""
        self.step(now)
        broadcast = packet.ident == BROADCAST_ID
        if not packet.checksum_ok:
            return b"" if broadcast else self._status(ErrorBit.CHECKSUM)
        code, p = packet.code, packet.params
        error = ErrorBit.NONE
        data = b""
        if code == Instruction.PING:
            # PING is answered whatever the status return level (never for broadcast)
            return b"" if broadcast else _encode(ident, self.error_bits())
        if code == Instruction.READ:
            if len(p) != 2 or p[0] + p[1] > TABLE_SIZE:
                error |= ErrorBit.INSTRUCTION if len(p) != 2 else ErrorBit.RANGE
            else:
                data = bytes(self.table[p[0] : p[0] + p[1]])
        elif code == Instruction.WRITE:
            error |= self._write(p) if p else ErrorBit.INSTRUCTION
        elif code == Instruction.REG_WRITE:
            if not p:
                error |= ErrorBit.INSTRUCTION
            else:
                self._registered = (p[0], bytes(p[1:]))
                self.table[Addr.REGISTERED] = 1
        elif code == Instruction.ACTION:
            if self._registered is None:
                error |= ErrorBit.INSTRUCTION
            else:
                addr, values = self._registered
                self._registered = None
                self.table[Addr.REGISTERED] = 0
                error |= self._write(bytes((addr,)) + values)
        elif code == Instruction.RESET:
            # the answer goes out under the old id and baud, then the factory table takes over
            answer = b"" if broadcast else self._status(error)
            self._factory_reset()
            return answer
        elif code == Instruction.SYNC_WRITE:
            error |= self._sync_write(p)
        else:
            error |= ErrorBit.INSTRUCTION
        if broadcast:
            return b""
        level = self.table[Addr.STATUS_RETURN_LEVEL]
        if level == 0 or (level == 1 and code != Instruction.READ):
            return b""
        return self._status(error, data)

    def _status(self, error: ErrorBit, data: bytes = b"") -> bytes:
        return _encode(self.ident, int(error | self.error_bits()), data)

    def _sync_write(self, p: bytes) -> ErrorBit:
        if len(p) < 2 or p[1] == 0 or (len(p) - 2) % (p[1] + 1):
            return ErrorBit.INSTRUCTION
        addr, size = p[0], p[1]
        for k in range(2, len(p), size + 1):
            if p[k] == self.ident:
                return self._write(bytes((addr,)) + p[k + 1 : k + 1 + size])
        return ErrorBit.NONE

    def _write(self, p: bytes) -> ErrorBit:
        """WRITE_DATA ``[address, data...]``: all items or none; returns the error bits."""
        addr, data = p[0], p[1:]
        if not data or addr + len(data) > TABLE_SIZE:
            return ErrorBit.RANGE
        staged = bytearray(self.table)
        staged[addr : addr + len(data)] = data
        # every touched item must be writable, whole, in range, and EEPROM unlocked
        k = addr
        end = addr + len(data)
        while k < end:
            item = _WRITABLE.get(k)
            if item is None:
                return ErrorBit.RANGE
            size, _default, hi = item
            if k + size > end or int.from_bytes(staged[k : k + size], "little") > hi:
                return ErrorBit.RANGE
            if k < _EEPROM_END and self.table[Addr.LOCK]:
                return ErrorBit.RANGE
            k += size
        goal = int.from_bytes(staged[Addr.GOAL_POSITION : Addr.GOAL_POSITION + 2], "little")
        cw = int.from_bytes(staged[Addr.CW_ANGLE_LIMIT : Addr.CW_ANGLE_LIMIT + 2], "little")
        ccw = int.from_bytes(staged[Addr.CCW_ANGLE_LIMIT : Addr.CCW_ANGLE_LIMIT + 2], "little")
        if addr <= Addr.GOAL_POSITION + 1 and end > Addr.GOAL_POSITION and not cw <= goal <= ccw:
            return ErrorBit.ANGLE_LIMIT
        self.table[:] = staged
        return ErrorBit.NONE

    def _factory_reset(self) -> None:
        present = bytes(self.table[Addr.PRESENT_POSITION : Addr.MOVING + 1])
        self.table[:] = factory_table()
        self.table[Addr.PRESENT_POSITION : Addr.MOVING + 1] = present
        self._set(Addr.GOAL_POSITION, self.get(Addr.PRESENT_POSITION, 2), 2)
        self._set(Addr.TORQUE_ENABLE, 0)
        self._registered = None

    # ------------------------------------------------------------ motion

    def speed_ticks_s(self) -> float:
        """Joint-mode speed toward the goal (ticks/s) from Moving Speed."""
        units = self.get(Addr.MOVING_SPEED, 2)
        rpm = NO_LOAD_RPM if units == 0 else min(units * SPEED_UNIT_RPM, NO_LOAD_RPM)
        return rpm * 6.0 / TICK_DEG

    def step(self, now: float) -> None:
        """Advance the motion to ``now`` (s); idempotent for an unchanged ``now``."""
        last = self._last_step
        self._last_step = now
        dt = 0.0 if last is None else max(0.0, now - last)
        if self.overload:
            self._set(Addr.TORQUE_ENABLE, 0)
        torque = self.table[Addr.TORQUE_ENABLE] == 1
        goal = self.get(Addr.GOAL_POSITION, 2)
        delta = goal - self.position
        moving = torque and not self.stalled and abs(delta) > 0.0
        if moving and dt > 0.0:
            stride = self.speed_ticks_s() * dt
            if abs(delta) <= stride:
                self.position = float(goal)
            else:
                self.position += math.copysign(stride, delta)
            self._velocity_ticks_s = math.copysign(self.speed_ticks_s(), delta)
        elif not moving:
            self._velocity_ticks_s = 0.0
        present = round(self.position)
        self._set(Addr.PRESENT_POSITION, present, 2)
        still_moving = torque and present != goal
        self._set(Addr.MOVING, int(still_moving))
        self._set(
            Addr.PRESENT_SPEED,
            _signed11(self._velocity_ticks_s * TICK_DEG / 6.0 / SPEED_UNIT_RPM),
            2,
        )
        if self.stalled and torque:
            load = 1023.0
        elif still_moving:
            load = 100.0
        else:
            load = 30.0 if torque else 0.0
        self._set(Addr.PRESENT_LOAD, _signed11(math.copysign(load, delta) if delta else load), 2)


def _signed11(value: float) -> int:
    """Dynamixel sign-magnitude: 0..1023 counter-clockwise, 1024..2047 clockwise (bit 10)."""
    mag = min(1023, round(abs(value)))
    return mag if value >= 0 else mag | 0x400
