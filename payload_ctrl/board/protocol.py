"""The board wire protocol's numbers and commands (docs/board-protocol.md).

Sans-I/O and shared by both ends (the companion's link and the emulated board): the message ids,
the enums and limits of the fields, and the companion -> board messages; the reports are in
``payload_ctrl.board.reports``, the frames in ``payload_ctrl.board.framing``. Multi-byte fields are
little-endian (the STM32's own order).

Joint positions travel as AX-12A servo ticks (0..1023, 0.29 degree a tick) and speeds as AX-12A
moving-speed units (0.111 RPM a unit): the board passes them to the servos unchanged, needs no
floating point, and the companion owns the one joint calibration (``payload_ctrl.kinematics.arm``).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum, IntFlag
from typing import ClassVar, Self

from payload_ctrl.core.events import NO_SEQ
from payload_ctrl.errors import InvalidInputError

MAX_SEQ = NO_SEQ - 1
"""The largest command seq (0xFFFE); NO_SEQ (0xFFFF) in STATUS means none taken yet."""
MAX_UNITS = 1023
"""The largest AX-12A position tick, moving-speed unit and torque value (10 bits)."""
NO_POSITION = 0xFFFF
"""Servo position of a status report when that servo did not answer."""
WHOLE_POLL_FIRMWARE = (1, 3, 0)
"""The first firmware whose STATUS shows only a poll read whole (docs/board-protocol.md "Servo
side"), the timing the way check takes the readings at (``kinematics.starts.READ_GAP_S``)."""
SERVOS = 3
FULL_TORQUE = MAX_UNITS
"""AX-12A Torque Limit of a servo at its full torque (the power-on value with Max Torque 1023)."""
MIN_TORQUE_LIMIT = 205
"""The lowest torque limit LIMIT takes (20 % of the maximum torque): below it a servo may not hold
the arm's own weight, so a limit could let the arm fall."""
NO_SERVO_ID = 0xFF
"""INFO ``stray_id`` when the board's bus scan found no servo at an id it does not drive."""


class MsgId(IntEnum):
    """Message ids (BaCa ids 0x00-0x99 belong to the MRS system)."""

    ARM_COMMAND = 0xA0
    PARK = 0xA1
    MAGNET = 0xA2
    PING = 0xA3
    INFO_REQUEST = 0xA4
    LIMIT = 0xA5
    STATUS = 0xB0
    REFUSAL = 0xB1
    INFO = 0xB2


class MagnetOp(IntEnum):
    """Magnet action on the wire."""

    KEEP = 0
    GRAB = 1
    RELEASE = 2


_MAGNET_OPS = frozenset(int(op) for op in MagnetOp)


class MagnetReport(IntEnum):
    """Magnet state on the wire, as the board believes it."""

    OFF = 0
    MAGNETISING = 1
    ON = 2
    DEMAGNETISING = 3
    UNKNOWN = 4


class RefusalReason(IntEnum):
    """Why the board refused a frame (REFUSAL ``reason``)."""

    BAD_CHECKSUM = 1
    UNKNOWN_ID = 2
    BAD_LENGTH = 3
    OUTSIDE_LIMITS = 4
    BUSY = 5
    BAD_VALUE = 6


class StatusBits(IntFlag):
    """STATUS ``flags`` bits."""

    NONE = 0
    LIMIT_REFUSED = 0x0001
    """The last command was refused by the board's travel-limit check (cleared by the next one
    taken)."""
    SERVO_TIMEOUT = 0x0002
    """At least one servo did not answer the poll shown, or was read late in it (its position
    reads NO_POSITION; docs/board-protocol.md "Servo side")."""
    PARKING = 0x0004
    """The boot park is running; commands are refused BUSY until it ends."""
    SERVO_ERROR = 0x0008
    """At least one servo reported Dynamixel error bits in its last status packet."""
    BROWNOUT_RESET = 0x0010
    """The last reset was a brown-out (supply dip), not a power-on."""
    MAGNET_PENDING = 0x0020
    """A magnet action waits: an ARM_COMMAND's for the arm to arrive, or any for the EPM's duty
    budget (firmware 1.2.0)."""
    SERVO_SHUTDOWN = 0x0040
    """A servo's Torque Limit reads 0: its alarm Shutdown stopped it, and it gives no torque
    until its power is cycled (firmware 1.2.0)."""
    TX_OVERFLOW = 0x0080
    """The board dropped a frame it had to send (its output buffer was full) since the last
    STATUS it sent (firmware 1.2.0)."""


def _seq(value: int) -> None:
    if type(value) is not int or not 0 <= value <= MAX_SEQ:
        raise InvalidInputError(f"seq = {value!r}: need an integer in 0..{MAX_SEQ}")


def _magnet_op(value: int) -> None:
    """Raise unless ``value`` is a MagnetOp (a set lookup: the enum's own call is Python code)."""
    if value not in _MAGNET_OPS:
        raise InvalidInputError(f"magnet action = {value!r}: need one of {sorted(_MAGNET_OPS)}")


def _triple(v: tuple[int, int, int], what: str, hi: int) -> None:
    """Raise unless ``v`` is a tuple of three ints in 0..hi (unrolled: this is the hot path)."""
    if type(v) is tuple and len(v) == SERVOS:
        a, b, c = v
        if (
            type(a) is int
            and type(b) is int
            and type(c) is int
            and 0 <= a <= hi
            and 0 <= b <= hi
            and 0 <= c <= hi
        ):
            return
    raise InvalidInputError(f"{what} = {v!r}: need a tuple of three integers in 0..{hi}")


def _torque_limits(v: tuple[int, int, int]) -> None:
    """Raise unless each of ``v`` is 0 (full torque) or MIN_TORQUE_LIMIT..FULL_TORQUE."""
    _triple(v, "torque_limits", FULL_TORQUE)
    low = [t for t in v if 0 < t < MIN_TORQUE_LIMIT]
    if low:
        raise InvalidInputError(
            f"torque_limits = {v!r}: {low[0]} is below {MIN_TORQUE_LIMIT} (20 % of the maximum"
            " torque, where a servo may no longer hold the arm); 0 = full torque"
        )


# ---------------------------------------------------------------- companion -> board


@dataclass(frozen=True, slots=True)
class ArmCommand:
    """Move the three servos and apply a magnet action (id 0xA0, 15 payload bytes).

    Attributes
    ----------
    seq:
        Sequence number, 0..0xFFFE; the board echoes the last one it took in STATUS.
    goal_ticks:
        Goal positions, AX-12A ticks 0..1023 (0.29 degree a tick), servo 1..3.
    speed_units:
        Moving speeds, AX-12A units 0..1023 (0.111 RPM a unit); 0 = the board's own speed limit.
        The board clamps every speed to its limit.
    magnet:
        Magnet action, applied once all three servos have reached their goals; a later motion or
        magnet command replaces it, and a reset forgets it (so it can never release late).
    """

    seq: int
    goal_ticks: tuple[int, int, int]
    speed_units: tuple[int, int, int]
    magnet: MagnetOp = MagnetOp.KEEP
    MSG_ID: ClassVar[MsgId] = MsgId.ARM_COMMAND
    STRUCT: ClassVar[struct.Struct] = struct.Struct("<HHHHHHHB")

    def __post_init__(self) -> None:
        _seq(self.seq)
        _triple(self.goal_ticks, "goal_ticks", MAX_UNITS)
        _triple(self.speed_units, "speed_units", MAX_UNITS)
        _magnet_op(self.magnet)

    def payload(self) -> bytes:
        return self.STRUCT.pack(self.seq, *self.goal_ticks, *self.speed_units, self.magnet)

    @classmethod
    def from_payload(cls, data: bytes) -> ArmCommand:
        seq, g1, g2, g3, s1, s2, s3, magnet = cls.STRUCT.unpack(data)
        return cls(seq, (g1, g2, g3), (s1, s2, s3), MagnetOp(magnet))


@dataclass(frozen=True, slots=True)
class ParkCommand:
    """Move to the board's parking pose at the speed limits (id 0xA1); the magnet is kept."""

    seq: int
    MSG_ID: ClassVar[MsgId] = MsgId.PARK
    STRUCT: ClassVar[struct.Struct] = struct.Struct("<H")

    def __post_init__(self) -> None:
        _seq(self.seq)

    def payload(self) -> bytes:
        return self.STRUCT.pack(self.seq)

    @classmethod
    def from_payload(cls, data: bytes) -> ParkCommand:
        return cls(*cls.STRUCT.unpack(data))


@dataclass(frozen=True, slots=True)
class MagnetCommand:
    """Apply a magnet action without moving (id 0xA2)."""

    seq: int
    action: MagnetOp
    MSG_ID: ClassVar[MsgId] = MsgId.MAGNET
    STRUCT: ClassVar[struct.Struct] = struct.Struct("<HB")

    def __post_init__(self) -> None:
        _seq(self.seq)
        _magnet_op(self.action)

    def payload(self) -> bytes:
        return self.STRUCT.pack(self.seq, self.action)

    @classmethod
    def from_payload(cls, data: bytes) -> MagnetCommand:
        seq, action = cls.STRUCT.unpack(data)
        return cls(seq, MagnetOp(action))


class _Request:
    """A request without a payload: the board answers it at once and changes nothing."""

    __slots__ = ()
    STRUCT: ClassVar[struct.Struct] = struct.Struct("<")

    def payload(self) -> bytes:
        return b""

    @classmethod
    def from_payload(cls, data: bytes) -> Self:
        cls.STRUCT.unpack(data)
        return cls()


@dataclass(frozen=True, slots=True)
class Ping(_Request):
    """Ask for a status report now (id 0xA3, no payload)."""

    MSG_ID: ClassVar[MsgId] = MsgId.PING


@dataclass(frozen=True, slots=True)
class InfoRequest(_Request):
    """Ask for the board's identity now (id 0xA4, no payload): answered with an INFO frame."""

    MSG_ID: ClassVar[MsgId] = MsgId.INFO_REQUEST


@dataclass(frozen=True, slots=True)
class LimitCommand:
    """Cap the servos' torque and speed (id 0xA5, 14 payload bytes); moves nothing.

    Attributes
    ----------
    seq:
        Sequence number, 0..0xFFFE (taken like any command: STATUS ``last_seq``, re-sends).
    torque_limits:
        AX-12A Torque Limit (RAM) per servo, 0..1023 of the maximum torque; 0 = full torque;
        1..204 are refused (below 20 % a servo may not hold the arm).
    speed_limits:
        Speed cap per servo, AX-12A units (0.111 RPM); 0 = the board's own speed limit. Every
        later ARM_COMMAND and PARK runs at most this fast; a motion under way keeps its speed.
    """

    seq: int
    torque_limits: tuple[int, int, int]
    speed_limits: tuple[int, int, int]
    MSG_ID: ClassVar[MsgId] = MsgId.LIMIT
    STRUCT: ClassVar[struct.Struct] = struct.Struct("<HHHHHHH")

    def __post_init__(self) -> None:
        _seq(self.seq)
        _torque_limits(self.torque_limits)
        _triple(self.speed_limits, "speed_limits", MAX_UNITS)

    def payload(self) -> bytes:
        return self.STRUCT.pack(self.seq, *self.torque_limits, *self.speed_limits)

    @classmethod
    def from_payload(cls, data: bytes) -> LimitCommand:
        seq, t1, t2, t3, s1, s2, s3 = cls.STRUCT.unpack(data)
        return cls(seq, (t1, t2, t3), (s1, s2, s3))


Command = ArmCommand | ParkCommand | MagnetCommand | Ping | InfoRequest | LimitCommand
"""Companion -> board."""
Request = Ping | InfoRequest
"""Companion -> board frames that are no command: the board answers them and changes nothing."""
COMMAND_IDS = frozenset(
    {
        MsgId.ARM_COMMAND,
        MsgId.PARK,
        MsgId.MAGNET,
        MsgId.PING,
        MsgId.INFO_REQUEST,
        MsgId.LIMIT,
    }
)
REPORT_IDS = frozenset({MsgId.STATUS, MsgId.REFUSAL, MsgId.INFO})
