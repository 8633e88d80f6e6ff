"""The board wire protocol: MRS BaCa framing and the messages of docs/board-protocol.md.

Sans-I/O and shared by both ends (the companion's link and the emulated board): ``encode(msg)``
turns a message into the bytes of one frame; ``BacaDecoder.feed(data)`` turns any byte string into
messages and ``Rejected`` notes. A frame is ``'b' | size | id | payload | checksum`` where ``size``
counts the id byte and the payload and ``checksum`` is the low 8 bits of the sum of every byte
before it, ``'b'`` included. Multi-byte fields are little-endian (the STM32's own order).

Joint positions travel as AX-12A servo ticks (0..1023, 0.29 degree a tick) and speeds as AX-12A
moving-speed units (0.111 RPM a unit): the board passes them to the servos unchanged, needs no
floating point, and the companion owns the one joint calibration (``payload_ctrl.kinematics.arm``).
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from enum import IntEnum, IntFlag
from typing import ClassVar, Self

from payload_ctrl.core.events import NO_SEQ
from payload_ctrl.errors import InvalidInputError

START_BYTE = 0x62
"""ASCII ``'b'``: every BaCa frame starts with it."""
MAX_SIZE = 64
"""Largest ``size`` byte this protocol accepts (our longest frame has 33); a larger one is taken
for garbage, so a stray ``'b'`` never makes the decoder wait for up to 255 bytes."""
MAX_SEQ = 0xFFFE
NO_POSITION = 0xFFFF
"""Servo position of a status report when that servo did not answer."""
SERVOS = 3
FULL_TORQUE = 1023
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
    """At least one servo did not answer the last poll (its position reads NO_POSITION)."""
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


_FLAG_BITS = 0x00FF
_FLAGS = tuple(StatusBits(i) for i in range(_FLAG_BITS + 1))
_MOVING = tuple((bool(i & 1), bool(i & 2), bool(i & 4)) for i in range(8))
_MAGNET_REPORTS = {m.value: m for m in MagnetReport}
"""``MagnetReport(v)`` without the enum's call (Python code) at every STATUS."""


class DropReason(IntEnum):
    """Why the decoder dropped a candidate frame (also the board's refusal reason)."""

    BAD_CHECKSUM = RefusalReason.BAD_CHECKSUM
    UNKNOWN_ID = RefusalReason.UNKNOWN_ID
    BAD_LENGTH = RefusalReason.BAD_LENGTH
    BAD_VALUE = RefusalReason.BAD_VALUE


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
        _triple(self.goal_ticks, "goal_ticks", 1023)
        _triple(self.speed_units, "speed_units", 1023)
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
        _triple(self.speed_limits, "speed_limits", 1023)

    def payload(self) -> bytes:
        return self.STRUCT.pack(self.seq, *self.torque_limits, *self.speed_limits)

    @classmethod
    def from_payload(cls, data: bytes) -> LimitCommand:
        seq, t1, t2, t3, s1, s2, s3 = cls.STRUCT.unpack(data)
        return cls(seq, (t1, t2, t3), (s1, s2, s3))


# ---------------------------------------------------------------- board -> companion


@dataclass(frozen=True, slots=True)
class ServoReport:
    """One servo in a status report.

    Attributes
    ----------
    position_ticks:
        Present position, ticks 0..1023, or NO_POSITION when the servo did not answer.
    load:
        Present load, signed per mille of the maximum torque (+ = counter-clockwise), -1023..1023.
    error:
        Dynamixel error bits of the servo's last status packet.
    temperature_c:
        Internal temperature, degrees Celsius.
    """

    position_ticks: int
    load: int = 0
    error: int = 0
    temperature_c: int = 0


@dataclass(frozen=True, slots=True)
class StatusReport:
    """The board's state (id 0xB0, 28 payload bytes), periodic and after every command.

    Attributes
    ----------
    last_seq:
        Sequence number of the last command taken since boot (NO_SEQ before the first).
    boot_count:
        Resets since the board was flashed (kept in flash; wraps at 65536).
    flags:
        StatusBits bits.
    magnet:
        The magnet as the board believes it.
    moving:
        Servo 1..3 still moving towards its goal.
    voltage_dv:
        Input voltage in 0.1 V (the lowest a servo reports; 0 when none answered).
    rx_errors:
        Candidate frames the board dropped since boot (wraps at 256).
    servos:
        Servo 1..3.
    """

    last_seq: int
    boot_count: int
    flags: StatusBits
    magnet: MagnetReport
    moving: tuple[bool, bool, bool]
    voltage_dv: int
    rx_errors: int
    servos: tuple[ServoReport, ServoReport, ServoReport] = field(
        default=(ServoReport(512), ServoReport(512), ServoReport(512))
    )
    MSG_ID: ClassVar[MsgId] = MsgId.STATUS
    STRUCT: ClassVar[struct.Struct] = struct.Struct("<HHHBBBB" + "HhBB" * SERVOS)

    def payload(self) -> bytes:
        m = self.moving
        servo_fields: list[int] = []
        for s in self.servos:
            servo_fields += (s.position_ticks, s.load, s.error, s.temperature_c)
        return self.STRUCT.pack(
            self.last_seq,
            self.boot_count,
            self.flags,
            self.magnet,
            int(m[0]) | int(m[1]) << 1 | int(m[2]) << 2,
            self.voltage_dv,
            self.rx_errors,
            *servo_fields,
        )

    @classmethod
    def from_payload(cls, data: bytes) -> StatusReport:
        v = cls.STRUCT.unpack(data)
        seq, boot, flags, magnet, moving, volt, rx = v[:7]
        if moving > 0b111 or flags & ~_FLAG_BITS:
            raise ValueError("undefined moving or flag bits")
        magnet_report = _MAGNET_REPORTS.get(magnet)
        if magnet_report is None:
            raise ValueError(f"{magnet} is not a valid MagnetReport")
        m = _MOVING[moving]
        s = v[7:]
        servos = (
            ServoReport(*s[0:4]),
            ServoReport(*s[4:8]),
            ServoReport(*s[8:12]),
        )
        return cls(
            seq,
            boot,
            _FLAGS[flags],
            magnet_report,
            m,
            volt,
            rx,
            servos,
        )


@dataclass(frozen=True, slots=True)
class RefusalReport:
    """The board refused a frame and did nothing (id 0xB1, 4 payload bytes).

    ``detail``: for OUTSIDE_LIMITS the joint 1..3; for UNKNOWN_ID and BAD_LENGTH the frame's id;
    else 0.
    """

    seq: int
    reason: RefusalReason
    detail: int = 0
    MSG_ID: ClassVar[MsgId] = MsgId.REFUSAL
    STRUCT: ClassVar[struct.Struct] = struct.Struct("<HBB")

    def payload(self) -> bytes:
        return self.STRUCT.pack(self.seq, self.reason, self.detail)

    @classmethod
    def from_payload(cls, data: bytes) -> RefusalReport:
        seq, reason, detail = cls.STRUCT.unpack(data)
        return cls(seq, RefusalReason(reason), detail)


@dataclass(frozen=True, slots=True)
class ServoInfo:
    """One servo in an INFO frame.

    Attributes
    ----------
    servo_id:
        The Dynamixel id the board drives for this joint (compiled into its firmware).
    model:
        The servo's Model Number (control table address 0; 12 = AX-12A), as read when the board
        last set the servo up; 0 when it has not answered since the board's boot.
    firmware:
        The servo's own Firmware Version (address 2); 0 when not read.
    torque_limit:
        The Torque Limit the board last wrote (0..1023; 1023 = full torque).
    speed_limit:
        The board's speed cap for this servo now, AX-12A units (0.111 RPM).
    """

    servo_id: int
    model: int
    firmware: int
    torque_limit: int
    speed_limit: int


@dataclass(frozen=True, slots=True)
class InfoReport:
    """The board's identity (id 0xB2, 32 payload bytes), the answer to INFO_REQUEST.

    Attributes
    ----------
    version:
        The board firmware's version (major, minor, patch).
    build_id:
        The build's id: the first 32 bits of the git commit it was built from (0 = unknown).
    stray_id:
        A Dynamixel id the board does not drive at which a servo answered its bus scan (the scan
        runs while a servo does not answer: a servo set up with the wrong id); NO_SERVO_ID = none.
    servos:
        Servo 1..3.
    """

    version: tuple[int, int, int]
    build_id: int
    stray_id: int
    servos: tuple[ServoInfo, ServoInfo, ServoInfo]
    MSG_ID: ClassVar[MsgId] = MsgId.INFO
    STRUCT: ClassVar[struct.Struct] = struct.Struct("<BBBBI" + "BBHHH" * SERVOS)

    def payload(self) -> bytes:
        fields: list[int] = []
        for s in self.servos:
            fields += (s.servo_id, s.firmware, s.model, s.torque_limit, s.speed_limit)
        return self.STRUCT.pack(*self.version, self.stray_id, self.build_id, *fields)

    @classmethod
    def from_payload(cls, data: bytes) -> InfoReport:
        v = cls.STRUCT.unpack(data)
        major, minor, patch, stray, build = v[:5]
        s = v[5:]
        servos = tuple(
            ServoInfo(s[k], s[k + 2], s[k + 1], s[k + 3], s[k + 4]) for k in range(0, 15, 5)
        )
        if any(x.torque_limit > FULL_TORQUE or x.speed_limit > 1023 for x in servos):
            raise ValueError("torque or speed limit above 1023")
        return cls((major, minor, patch), build, stray, (servos[0], servos[1], servos[2]))


Command = ArmCommand | ParkCommand | MagnetCommand | Ping | InfoRequest | LimitCommand
"""Companion -> board."""
Request = Ping | InfoRequest
"""Companion -> board frames that are no command: the board answers them and changes nothing."""
Report = StatusReport | RefusalReport | InfoReport
"""Board -> companion."""
Message = Command | Report

MESSAGE_TYPES: dict[int, type[Message]] = {
    cls.MSG_ID: cls
    for cls in (
        ArmCommand,
        ParkCommand,
        MagnetCommand,
        Ping,
        InfoRequest,
        LimitCommand,
        StatusReport,
        RefusalReport,
        InfoReport,
    )
}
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
_SEQ_IDS = frozenset({MsgId.ARM_COMMAND, MsgId.PARK, MsgId.MAGNET, MsgId.LIMIT})
"""Commands whose first two payload bytes are their sequence number."""
REPORT_IDS = frozenset({MsgId.STATUS, MsgId.REFUSAL, MsgId.INFO})


def checksum(data: bytes | bytearray | memoryview) -> int:
    """BaCa checksum: the low 8 bits of the sum of ``data`` (every byte before the checksum)."""
    return sum(data) & 0xFF


def encode_frame(msg_id: int, payload: bytes) -> bytes:
    """One BaCa frame around ``payload``; raises InvalidInputError when it cannot be framed."""
    if not 0 <= msg_id <= 0xFF or len(payload) + 1 > MAX_SIZE:
        raise InvalidInputError(f"cannot frame id {msg_id} with {len(payload)} payload bytes")
    head = bytes((START_BYTE, len(payload) + 1, msg_id)) + payload
    return head + bytes((sum(head) & 0xFF,))


def encode(msg: Message) -> bytes:
    """The bytes of one frame carrying ``msg``; raises InvalidInputError on an unsendable value."""
    try:
        payload = msg.payload()
    except struct.error as exc:
        raise InvalidInputError(f"{type(msg).__name__}: {exc}") from None
    return encode_frame(msg.MSG_ID, payload)


def payload_size(msg_id: MsgId) -> int:
    """Payload bytes (without the id) of a message."""
    return MESSAGE_TYPES[msg_id].STRUCT.size


@dataclass(frozen=True, slots=True)
class Rejected:
    """A candidate frame the decoder dropped.

    ``msg_id`` is the frame's id byte (it may be damaged when the checksum is bad); ``seq`` the
    sequence number of a command frame that was readable enough to tell it, else NO_SEQ.
    """

    reason: DropReason
    msg_id: int
    seq: int = NO_SEQ


@dataclass(slots=True)
class DecoderCounters:
    """What a decoder took and dropped since it was made."""

    frames: int = 0
    garbage_bytes: int = 0
    bad_checksum: int = 0
    unknown_id: int = 0
    bad_length: int = 0
    bad_value: int = 0

    @property
    def dropped(self) -> int:
        """Candidate frames dropped (garbage bytes not counted)."""
        return self.bad_checksum + self.unknown_id + self.bad_length + self.bad_value


class BacaDecoder:
    """Bytes in, messages out; never raises on input.

    Parameters
    ----------
    accept:
        Message ids this end takes; others count as UNKNOWN_ID (a board takes COMMAND_IDS, a
        companion REPORT_IDS).

    A candidate frame starts at a ``'b'`` followed by a size of 1..MAX_SIZE. When the checksum
    fails the decoder steps one byte past that ``'b'`` and scans again, so a real frame hidden in
    a false start is still found; bytes that start no candidate count as garbage.
    """

    def __init__(self, accept: Iterable[int]) -> None:
        self._accept = frozenset(accept)
        self._buf = bytearray()
        self.counters = DecoderCounters()

    @property
    def pending(self) -> int:
        """Bytes held waiting for the rest of a frame."""
        return len(self._buf)

    @property
    def wanted(self) -> int:
        """Bytes that must still come before ``feed`` can complete or drop a frame (>= 1).

        After a feed the held bytes are empty, a lone ``'b'``, or a candidate frame with a valid
        size: feeding fewer bytes than this gives nothing, so a reader of many small chunks may
        hold them until this many have come and feed them at once, with the same result.
        """
        buf = self._buf
        if len(buf) < 2:
            return 4 - len(buf)  # the shortest frame: 'b', size 1, id, checksum
        return max(1, buf[1] + 3 - len(buf))

    def feed(self, data: bytes | bytearray | memoryview) -> list[Message | Rejected]:
        """Add received bytes; return the messages and rejections they complete, in order."""
        buf = self._buf
        buf += data
        out: list[Message | Rejected] = []
        c = self.counters
        n = len(buf)
        i = 0
        while i < n:
            j = buf.find(START_BYTE, i)
            if j < 0:
                c.garbage_bytes += n - i
                i = n
                break
            c.garbage_bytes += j - i
            i = j
            if n - i < 2:
                break
            size = buf[i + 1]
            if size == 0 or size > MAX_SIZE:
                c.garbage_bytes += 1
                i += 1
                continue
            end = i + size + 3
            if end > n:
                break
            msg_id = buf[i + 2]
            if sum(buf[i : end - 1]) & 0xFF != buf[end - 1]:
                c.bad_checksum += 1
                out.append(Rejected(DropReason.BAD_CHECKSUM, msg_id))
                i += 1
                continue
            out.append(self._message(msg_id, bytes(buf[i + 3 : end - 1])))
            i = end
        del buf[:i]
        return out

    def _message(self, msg_id: int, payload: bytes) -> Message | Rejected:
        c = self.counters
        has_seq = msg_id in _SEQ_IDS and len(payload) >= 2
        seq = payload[0] | payload[1] << 8 if has_seq else NO_SEQ
        if msg_id not in self._accept or msg_id not in MESSAGE_TYPES:
            c.unknown_id += 1
            return Rejected(DropReason.UNKNOWN_ID, msg_id, seq)
        cls = MESSAGE_TYPES[msg_id]
        if len(payload) != cls.STRUCT.size:
            c.bad_length += 1
            return Rejected(DropReason.BAD_LENGTH, msg_id, seq)
        try:
            msg = cls.from_payload(payload)
        except (ValueError, InvalidInputError):
            c.bad_value += 1
            return Rejected(DropReason.BAD_VALUE, msg_id, seq)
        c.frames += 1
        return msg
