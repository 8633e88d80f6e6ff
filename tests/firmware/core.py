"""The firmware core's protocol functions (firmware/core/proto.h) through ctypes, for tests."""

from __future__ import annotations

import ctypes

from mcu_emulator.native import load
from payload_ctrl.board.framing import DropReason, Message, Rejected
from payload_ctrl.board.protocol import (
    ArmCommand,
    InfoRequest,
    LimitCommand,
    MagnetCommand,
    MagnetOp,
    MsgId,
    ParkCommand,
    Ping,
)
from payload_ctrl.board.reports import InfoReport, StatusReport


class Command(ctypes.Structure):
    """``proto_command_t``."""

    _fields_ = [
        ("reason", ctypes.c_uint8),
        ("id", ctypes.c_uint8),
        ("seq", ctypes.c_uint16),
        ("goal", ctypes.c_uint16 * 3),
        ("speed", ctypes.c_uint16 * 3),
        ("magnet", ctypes.c_uint8),
        ("torque", ctypes.c_uint16 * 3),
    ]


class DecoderCounters(ctypes.Structure):
    """``proto_counters_t``."""

    _fields_ = [
        (name, ctypes.c_uint32)
        for name in (
            "frames",
            "garbage_bytes",
            "bad_checksum",
            "unknown_id",
            "bad_length",
            "bad_value",
        )
    ]


class Decoder(ctypes.Structure):
    """``proto_decoder_t``."""

    _fields_ = [
        ("buf", ctypes.c_uint8 * 67),
        ("len", ctypes.c_uint8),
        ("counters", DecoderCounters),
    ]


class Servo(ctypes.Structure):
    _fields_ = [
        ("position", ctypes.c_uint16),
        ("load", ctypes.c_int16),
        ("error", ctypes.c_uint8),
        ("temperature_c", ctypes.c_uint8),
    ]


class Status(ctypes.Structure):
    """``proto_status_t``."""

    _fields_ = [
        ("last_seq", ctypes.c_uint16),
        ("boot_count", ctypes.c_uint16),
        ("flags", ctypes.c_uint16),
        ("magnet", ctypes.c_uint8),
        ("moving", ctypes.c_uint8),
        ("voltage_dv", ctypes.c_uint8),
        ("rx_errors", ctypes.c_uint8),
        ("servo", Servo * 3),
    ]


class ServoInfo(ctypes.Structure):
    """``proto_servo_info_t``."""

    _fields_ = [
        ("id", ctypes.c_uint8),
        ("firmware", ctypes.c_uint8),
        ("model", ctypes.c_uint16),
        ("torque_limit", ctypes.c_uint16),
        ("speed_limit", ctypes.c_uint16),
    ]


class Info(ctypes.Structure):
    """``proto_info_t``."""

    _fields_ = [
        ("version", ctypes.c_uint8 * 3),
        ("stray_id", ctypes.c_uint8),
        ("build_id", ctypes.c_uint32),
        ("servo", ServoInfo * 3),
    ]


SINK = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.POINTER(Command))


def lib() -> ctypes.CDLL:
    c = load()
    c.proto_feed.argtypes = [ctypes.POINTER(Decoder), ctypes.c_uint8, SINK, ctypes.c_void_p]
    c.proto_encode_status.argtypes = [ctypes.POINTER(Status), ctypes.c_char_p]
    c.proto_encode_status.restype = ctypes.c_size_t
    c.proto_encode_refusal.argtypes = [
        ctypes.c_uint16,
        ctypes.c_uint8,
        ctypes.c_uint8,
        ctypes.c_char_p,
    ]
    c.proto_encode_refusal.restype = ctypes.c_size_t
    c.proto_encode_info.argtypes = [ctypes.POINTER(Info), ctypes.c_char_p]
    c.proto_encode_info.restype = ctypes.c_size_t
    return c


def as_message(c: Command) -> Message | Rejected:
    """A classified frame as the Python codec's message or rejection."""
    if c.reason:
        return Rejected(DropReason(c.reason), c.id, c.seq)
    if c.id == MsgId.ARM_COMMAND:
        g, v = c.goal, c.speed
        return ArmCommand(c.seq, (g[0], g[1], g[2]), (v[0], v[1], v[2]), MagnetOp(c.magnet))
    if c.id == MsgId.PARK:
        return ParkCommand(c.seq)
    if c.id == MsgId.MAGNET:
        return MagnetCommand(c.seq, MagnetOp(c.magnet))
    if c.id == MsgId.LIMIT:
        t, v = c.torque, c.speed
        return LimitCommand(c.seq, (t[0], t[1], t[2]), (v[0], v[1], v[2]))
    if c.id == MsgId.INFO_REQUEST:
        return InfoRequest()
    return Ping()


class CoreDecoder:
    """The core's BaCa decoder, fed byte by byte as the firmware feeds it."""

    def __init__(self) -> None:
        self._lib = lib()
        self._d = Decoder()
        self._out: list[Message | Rejected] = []
        self._sink = SINK(lambda _ctx, cmd: self._out.append(as_message(cmd.contents)))

    @property
    def counters(self) -> DecoderCounters:
        counters: DecoderCounters = self._d.counters
        return counters

    def feed(self, data: bytes) -> list[Message | Rejected]:
        for b in data:
            self._lib.proto_feed(ctypes.byref(self._d), b, self._sink, None)
        out, self._out = self._out, []
        return out


def encode_status(r: StatusReport) -> bytes:
    s = Status(r.last_seq, r.boot_count, int(r.flags), int(r.magnet))
    s.moving = sum(1 << k for k, m in enumerate(r.moving) if m)
    s.voltage_dv = r.voltage_dv
    s.rx_errors = r.rx_errors
    for k, v in enumerate(r.servos):
        s.servo[k] = Servo(v.position_ticks, v.load, v.error, v.temperature_c)
    out = ctypes.create_string_buffer(64)
    n = lib().proto_encode_status(ctypes.byref(s), out)
    return out.raw[:n]


def encode_refusal(seq: int, reason: int, detail: int) -> bytes:
    out = ctypes.create_string_buffer(16)
    n = lib().proto_encode_refusal(seq, reason, detail, out)
    return out.raw[:n]


def encode_info(r: InfoReport) -> bytes:
    s = Info((ctypes.c_uint8 * 3)(*r.version), r.stray_id, r.build_id)
    for k, v in enumerate(r.servos):
        s.servo[k] = ServoInfo(v.servo_id, v.firmware, v.model, v.torque_limit, v.speed_limit)
    out = ctypes.create_string_buffer(64)
    n = lib().proto_encode_info(ctypes.byref(s), out)
    return out.raw[:n]
