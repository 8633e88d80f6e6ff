"""The board -> companion messages of the wire protocol (docs/board-protocol.md): STATUS,
REFUSAL and INFO, each packed to and unpacked from its payload.

Sans-I/O; ``from_payload`` raises ValueError on a field value the protocol does not define.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import ClassVar

from payload_ctrl.board.protocol import (
    FULL_TORQUE,
    MAX_UNITS,
    SERVOS,
    MagnetReport,
    MsgId,
    RefusalReason,
    StatusBits,
)

_FLAG_BITS = 0x00FF
_FLAGS = tuple(StatusBits(i) for i in range(_FLAG_BITS + 1))
_MOVING = tuple((bool(i & 1), bool(i & 2), bool(i & 4)) for i in range(8))
_MAGNET_REPORTS = {m.value: m for m in MagnetReport}
"""``MagnetReport(v)`` without the enum's call (Python code) at every STATUS."""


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
        if any(x.torque_limit > FULL_TORQUE or x.speed_limit > MAX_UNITS for x in servos):
            raise ValueError("torque or speed limit above 1023")
        return cls((major, minor, patch), build, stray, (servos[0], servos[1], servos[2]))


Report = StatusReport | RefusalReport | InfoReport
"""Board -> companion."""
