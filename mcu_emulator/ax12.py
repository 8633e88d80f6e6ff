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


# (size, default, min, max) for every writable item (e-Manual AX-12A control table: the ranges of
# Temperature Limit 0-100, Min/Max Voltage Limit 50-250 and Punch 0x20-0x3FF included); the rest of
# the table is read-only.
_WRITABLE: dict[int, tuple[int, int, int, int]] = {
    Addr.ID: (1, 1, 0, MAX_ID),
    Addr.BAUD_RATE: (1, 1, 0, 254),
    Addr.RETURN_DELAY_TIME: (1, 250, 0, 254),
    Addr.CW_ANGLE_LIMIT: (2, 0, 0, 1023),
    Addr.CCW_ANGLE_LIMIT: (2, 1023, 0, 1023),
    Addr.TEMPERATURE_LIMIT: (1, 70, 0, 100),
    Addr.MIN_VOLTAGE_LIMIT: (1, 60, 50, 250),
    Addr.MAX_VOLTAGE_LIMIT: (1, 140, 50, 250),
    Addr.MAX_TORQUE: (2, 1023, 0, 1023),
    Addr.STATUS_RETURN_LEVEL: (1, 2, 0, 2),
    Addr.ALARM_LED: (1, 36, 0, 127),
    Addr.SHUTDOWN: (1, 36, 0, 127),
    Addr.TORQUE_ENABLE: (1, 0, 0, 1),
    Addr.LED: (1, 0, 0, 1),
    Addr.CW_COMPLIANCE_MARGIN: (1, 1, 0, 255),
    Addr.CCW_COMPLIANCE_MARGIN: (1, 1, 0, 255),
    Addr.CW_COMPLIANCE_SLOPE: (1, 32, 1, 254),
    Addr.CCW_COMPLIANCE_SLOPE: (1, 32, 1, 254),
    Addr.GOAL_POSITION: (2, 512, 0, 1023),
    Addr.MOVING_SPEED: (2, 0, 0, 1023),
    Addr.TORQUE_LIMIT: (2, 1023, 0, 1023),
    Addr.LOCK: (1, 0, 0, 1),
    Addr.PUNCH: (2, 32, 0x20, 0x3FF),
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
    for addr, (size, default, _lo, _hi) in _WRITABLE.items():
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
        Fault: the servo cannot hold its load: it reports the overload error and, with the
        Shutdown register's overload bit (the default), its Torque Limit drops to 0 (e-Manual:
        recovered by writing Torque Limit again).
    external_load:
        Torque the load puts on the horn, a signed fraction of the maximum torque (+ = towards
        higher ticks): gravity on joints 2 and 3 (``mcu_emulator.gravity``).
    """

    table: bytearray = field(default_factory=factory_table)
    position: float = 512.0
    silent: bool = False
    stalled: bool = False
    overload: bool = False
    external_load: float = 0.0
    _registered: tuple[int, bytes] | None = None
    _last_step: float | None = None
    _velocity_ticks_s: float = 0.0
    _setpoint: float | None = None
    """Where the servo's own profile is, on its way to Goal Position (ticks)."""
    _shut_down: bool = False

    @classmethod
    def installed(cls, ident: int, baud_bps: float, position_ticks: float = 512.0) -> Ax12:
        """A servo set up for the board: its id and bus baud written, horn at ``position``."""
        servo = cls(position=position_ticks)
        servo.table[Addr.ID] = ident
        servo.table[Addr.BAUD_RATE] = baud_register(baud_bps)
        servo._set(Addr.PRESENT_POSITION, round(position_ticks), 2)
        servo._set(Addr.GOAL_POSITION, round(position_ticks), 2)
        servo._setpoint = float(round(position_ticks))
        return servo

    # ------------------------------------------------------------ table access

    @property
    def ident(self) -> int:
        return self.table[Addr.ID]

    def set_model_number(self, number: int) -> None:
        """Be another servo model: the read-only Model Number (address 0) reads ``number``."""
        self._set(Addr.MODEL_NUMBER, number, 2)

    def get(self, addr: int, size: int = 1) -> int:
        """An item of the control table (two-byte items little-endian)."""
        return int.from_bytes(self.table[addr : addr + size], "little")

    def _set(self, addr: int, value: int, size: int = 1) -> None:
        self.table[addr : addr + size] = value.to_bytes(size, "little")

    def hears(self, bus_baud_bps: float) -> bool:
        """Whether this servo can read a bus at ``bus_baud_bps`` (within 3 % of its own baud)."""
        own = baud_of(self.table[Addr.BAUD_RATE])
        return not self.silent and abs(own - bus_baud_bps) / bus_baud_bps <= 0.03

    def bit_rate_bps(self) -> float:
        """The servo's own bit rate, from its Baud Rate register."""
        return baud_of(self.table[Addr.BAUD_RATE])

    def return_delay_s(self) -> float:
        """How long the servo waits before it answers (s): Return Delay Time x 2 us."""
        return self.table[Addr.RETURN_DELAY_TIME] * 2e-6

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
            size, _default, lo, hi = item
            if k + size > end or not lo <= int.from_bytes(staged[k : k + size], "little") <= hi:
                return ErrorBit.RANGE
            if k < _EEPROM_END and self.table[Addr.LOCK]:
                return ErrorBit.RANGE
            if k == Addr.LOCK and self.table[Addr.LOCK] and staged[k] == 0:
                return ErrorBit.RANGE  # Lock = 1 lasts until the power is cut
            k += size
        goal = int.from_bytes(staged[Addr.GOAL_POSITION : Addr.GOAL_POSITION + 2], "little")
        cw = int.from_bytes(staged[Addr.CW_ANGLE_LIMIT : Addr.CW_ANGLE_LIMIT + 2], "little")
        ccw = int.from_bytes(staged[Addr.CCW_ANGLE_LIMIT : Addr.CCW_ANGLE_LIMIT + 2], "little")
        if addr <= Addr.GOAL_POSITION + 1 and end > Addr.GOAL_POSITION and not cw <= goal <= ccw:
            return ErrorBit.ANGLE_LIMIT
        self.table[:] = staged
        if addr <= Addr.TORQUE_LIMIT + 1 and end > Addr.TORQUE_LIMIT:
            self._shut_down = False  # rewriting Torque Limit recovers from a shutdown
        return ErrorBit.NONE

    def _factory_reset(self) -> None:
        present = bytes(self.table[Addr.PRESENT_POSITION : Addr.MOVING + 1])
        lock = self.table[Addr.LOCK]
        self.table[:] = factory_table()
        self.table[Addr.PRESENT_POSITION : Addr.MOVING + 1] = present
        self.table[Addr.LOCK] = lock
        self._set(Addr.GOAL_POSITION, self.get(Addr.PRESENT_POSITION, 2), 2)
        self._set(Addr.TORQUE_ENABLE, 0)
        self._registered = None
        self._setpoint = self.position
        self._shut_down = False

    def power_cycle(self) -> None:
        """Power off and on: EEPROM kept, RAM (24..49) back to its defaults, Lock released."""
        eeprom = bytes(self.table[:_EEPROM_END])
        present = bytes(self.table[Addr.PRESENT_POSITION : Addr.MOVING + 1])
        self.table[:] = factory_table()
        self.table[:_EEPROM_END] = eeprom
        self.table[Addr.PRESENT_POSITION : Addr.MOVING + 1] = present
        self._set(Addr.TORQUE_LIMIT, self.get(Addr.MAX_TORQUE, 2), 2)
        self._set(Addr.GOAL_POSITION, self.get(Addr.PRESENT_POSITION, 2), 2)
        self._registered = None
        self._setpoint = self.position
        self._shut_down = False

    @property
    def led_lit(self) -> bool:
        """The LED: on when LED = 1, or blinking for an error whose bit is set in Alarm LED."""
        return bool(self.table[Addr.LED]) or bool(self.error_bits() & self.table[Addr.ALARM_LED])

    # ------------------------------------------------------------ motion

    def speed_ticks_s(self) -> float:
        """Joint-mode speed toward the goal (ticks/s) from Moving Speed."""
        units = self.get(Addr.MOVING_SPEED, 2)
        rpm = NO_LOAD_RPM if units == 0 else min(units * SPEED_UNIT_RPM, NO_LOAD_RPM)
        return rpm * 6.0 / TICK_DEG

    def compliance_offset(self, load: float) -> float:
        """Where the horn settles against ``load`` (fraction of max torque, + = towards higher
        ticks), in ticks from the setpoint: inside the compliance margin the servo gives no
        torque; past it, Punch, rising along the compliance slope (ticks to full torque) to the
        torque available. A load beyond that torque pushes the horn to the end of the slope."""
        if load == 0.0:
            return 0.0
        towards_ccw = load > 0.0  # the load pushes the horn CCW (higher ticks)
        margin = self.table[
            Addr.CCW_COMPLIANCE_MARGIN if towards_ccw else Addr.CW_COMPLIANCE_MARGIN
        ]
        slope = self.table[Addr.CCW_COMPLIANCE_SLOPE if towards_ccw else Addr.CW_COMPLIANCE_SLOPE]
        punch = self.get(Addr.PUNCH, 2) / 1023.0
        need = min(abs(load), self.available_torque())
        offset = margin + max(0.0, need - punch) / max(1e-9, 1.0 - punch) * slope
        return offset if towards_ccw else -offset

    def available_torque(self) -> float:
        """Torque the servo may give, a fraction of the maximum (0 with torque off or shut down)."""
        if self.table[Addr.TORQUE_ENABLE] != 1:
            return 0.0
        return min(self.get(Addr.TORQUE_LIMIT, 2), self.get(Addr.MAX_TORQUE, 2)) / 1023.0

    def step(self, now: float) -> None:
        """Advance the motion to ``now`` (s); idempotent for an unchanged ``now``.

        The servo's profile (its setpoint) runs to Goal Position at Moving Speed; Moving is 1
        while it does. The horn follows the setpoint, displaced by its load within the compliance
        band, so a loaded joint settles near, not on, its goal tick.
        """
        last = self._last_step
        if last is not None and now < last:
            now = last  # an earlier time (a master behind another's bus time): nothing moves
        self._last_step = now
        dt = 0.0 if last is None else now - last
        errors = self.error_bits()
        if errors & self.table[Addr.SHUTDOWN] and not self._shut_down:
            self._shut_down = True  # e-Manual Shutdown: Torque Limit -> 0
            self._set(Addr.TORQUE_LIMIT, 0, 2)
        goal = self.get(Addr.GOAL_POSITION, 2)
        if self._setpoint is None:
            self._setpoint = self.position
        torque = self.available_torque() > 0.0
        setpoint = self._setpoint
        delta = goal - setpoint
        if torque and not self.stalled and delta and dt > 0.0:
            stride = self.speed_ticks_s() * dt
            setpoint = (
                float(goal) if abs(delta) <= stride else setpoint + math.copysign(stride, delta)
            )
        elif not torque:
            setpoint = self.position  # no drive: the profile stays where the horn is
        self._setpoint = setpoint
        previous = self.position
        if torque and not self.stalled:
            load = self.external_load
            self.position = min(1023.0, max(0.0, setpoint + self.compliance_offset(load)))
        self._velocity_ticks_s = (self.position - previous) / dt if dt > 0.0 else 0.0
        present = round(self.position)
        self._set(Addr.PRESENT_POSITION, present, 2)
        if self.stalled:
            still_moving = torque and abs(present - goal) > self.table[Addr.CW_COMPLIANCE_MARGIN]
        else:
            still_moving = torque and setpoint != goal
        self._set(Addr.MOVING, int(still_moving))
        self._set(
            Addr.PRESENT_SPEED,
            _signed11(self._velocity_ticks_s * TICK_DEG / 6.0 / SPEED_UNIT_RPM),
            2,
        )
        # the servo gives at most its Torque Limit: a blocked horn reads that, not full scale
        most = self.available_torque() * 1023.0
        if self.stalled and torque:
            load_pm = math.copysign(most, delta) if delta else most
        elif torque:
            # the servo's output torque holds the load; moving adds the gear train's friction
            friction = math.copysign(70.0, delta) if still_moving and delta else 0.0
            load_pm = max(-most, min(most, -self.external_load * 1023.0 + friction))
        else:
            load_pm = 0.0
        self._set(Addr.PRESENT_LOAD, _signed11(load_pm), 2)


def _signed11(value: float) -> int:
    """Dynamixel sign-magnitude: 0..1023 counter-clockwise, 1024..2047 clockwise (bit 10)."""
    mag = min(1023, round(abs(value)))
    return mag if value >= 0 else mag | 0x400
