"""The parsers that take outside bytes, each with its seeds, its checksum fix-up and its properties.

A target's ``check(data)`` feeds one input and raises :class:`PropertyBrokenError` when a
property breaks; any other exception than the parser's documented error type is an *escape*.
Properties:

- board codec, both directions (``BacaDecoder`` with REPORT_IDS and with COMMAND_IDS): never
  raises; every accepted message re-encodes to bytes found in the input (so its checksum is
  right); the same messages and counters as a plain reading of docs/board-protocol.md, and as the
  same bytes fed in random pieces; the counters account for every byte;
- MAVLink (``MavlinkCodec.decode`` of a datagram, its lean reader and pymavlink's parser): never
  raises; every packet pymavlink accepts is in the input with a right CRC (checked here, not by
  pymavlink); the lean reader, when it takes a datagram, gives exactly pymavlink's packets; the
  codec's counters account for every packet (events + ignored + foreign vehicle data = packets,
  drops = drop events);
- configuration (``load_config_text``): raises nothing but ConfigError; a configuration it
  accepts is written back by ``dump_toml`` and reads back equal (every one, or every n-th in
  long runs: ``ConfigTarget.round_trip_every``).
"""

from __future__ import annotations

import math
import random
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.board.framing import (
    MESSAGE_TYPES,
    START_BYTE,
    BacaDecoder,
    DecoderCounters,
    Rejected,
    encode,
)
from payload_ctrl.board.protocol import (
    COMMAND_IDS,
    MAX_SEQ,
    REPORT_IDS,
    ArmCommand,
    InfoRequest,
    LimitCommand,
    MagnetCommand,
    MagnetOp,
    MagnetReport,
    ParkCommand,
    Ping,
    RefusalReason,
    StatusBits,
)
from payload_ctrl.board.reports import (
    InfoReport,
    RefusalReport,
    ServoInfo,
    ServoReport,
    StatusReport,
)
from payload_ctrl.config import default_config, dump_toml, load_config_text
from payload_ctrl.errors import ConfigError
from payload_ctrl.mavlink.adapter import MavlinkCodec
from payload_ctrl.mavlink.lean import lean_table, read_datagram
from payload_ctrl.mavlink.messages import LinkDrop
from tests.fuzzing.mutator import Mutator


class PropertyBrokenError(AssertionError):
    """A property of a parser broke for one input."""


@dataclass
class Tally:
    """What one target's run saw."""

    inputs: int = 0
    escapes: int = 0
    violations: int = 0
    accepted: int = 0
    """Messages, packets or configurations the parser accepted."""
    refused: int = 0
    """Frames, packets or files it refused (counted by its own counters or errors)."""
    wrong_checksum_accepts: int = 0
    first_failures: list[str] = field(default_factory=list)


# ---------------------------------------------------------------- board codec


def _status(seq: int, magnet: MagnetReport, flags: StatusBits) -> StatusReport:
    servos = (ServoReport(512, 0, 0, 30), ServoReport(300, -10, 0x20, 41))
    return StatusReport(
        seq, 7, flags, magnet, (True, False, True), 118, 3, (*servos, ServoReport(0xFFFF))
    )


REPORTS: list[Any] = [
    _status(12, MagnetReport.ON, StatusBits.SERVO_ERROR),
    _status(MAX_SEQ, MagnetReport.DEMAGNETISING, StatusBits.PARKING | StatusBits.SERVO_TIMEOUT),
    RefusalReport(33, RefusalReason.BAD_CHECKSUM, 0),
    RefusalReport(0xFFFF, RefusalReason.OUTSIDE_LIMITS, 2),
    InfoReport(
        (1, 1, 0),
        0x8A4210E0,
        4,
        (
            ServoInfo(1, 12, 24, 1023, 90),
            ServoInfo(2, 0, 0, 1023, 135),
            ServoInfo(3, 12, 24, 409, 9),
        ),
    ),
]
COMMANDS: list[Any] = [
    ArmCommand(5, (512, 0, 1023), (100, 0, 1023), MagnetOp.GRAB),
    ArmCommand(MAX_SEQ, (1, 2, 3), (0, 0, 0), MagnetOp.KEEP),
    ParkCommand(9),
    MagnetCommand(10, MagnetOp.RELEASE),
    Ping(),
    InfoRequest(),
    LimitCommand(11, (409, 205, 0), (9, 1023, 0)),
]


def _board_seeds(messages: list[Any]) -> list[bytes]:
    frames = [encode(m) for m in messages]
    return [*frames, b"".join(frames), b"\x00\x62" + frames[0] + b"xx" + frames[-1]]


def _fix_board(data: bytes, rng: random.Random) -> bytes:
    """Recompute the checksum of the candidate frame at a random ``'b'`` (its size as it is)."""
    starts = [i for i, b in enumerate(data) if b == START_BYTE]
    if not starts:
        return data
    i = rng.choice(starts)
    if i + 1 >= len(data):
        return data
    end = i + data[i + 1] + 3
    if end > len(data):
        return data
    out = bytearray(data)
    out[end - 1] = sum(out[i : end - 1]) & 0xFF
    return bytes(out)


def reference_scan(data: bytes, accept: frozenset[int]) -> tuple[list[tuple[str, int]], Any]:
    """docs/board-protocol.md's receiver, read literally: the verdicts and counters for ``data``.

    Verdicts are ``(what, msg_id)``; a complete message is ``("message", id)``. Returns also the
    counters (a DecoderCounters) and the bytes still waiting, as ``counters.pending``.
    """
    counters = DecoderCounters()
    verdicts: list[tuple[str, int]] = []
    i, n = 0, len(data)
    while i < n:
        if data[i] != START_BYTE:
            counters.garbage_bytes += 1
            i += 1
            continue
        if n - i < 2:
            break
        size = data[i + 1]
        if not 1 <= size <= 64:
            counters.garbage_bytes += 1
            i += 1
            continue
        if i + size + 3 > n:
            break
        frame = data[i : i + size + 3]
        msg_id = frame[2]
        if sum(frame[:-1]) % 256 != frame[-1]:
            counters.bad_checksum += 1
            verdicts.append(("bad_checksum", msg_id))
            i += 1
            continue
        payload = frame[3:-1]
        i += size + 3
        if msg_id not in accept or msg_id not in MESSAGE_TYPES:
            counters.unknown_id += 1
            verdicts.append(("unknown_id", msg_id))
        elif len(payload) != MESSAGE_TYPES[msg_id].STRUCT.size:
            counters.bad_length += 1
            verdicts.append(("bad_length", msg_id))
        else:
            try:
                MESSAGE_TYPES[msg_id].from_payload(payload)
            except ValueError:
                counters.bad_value += 1
                verdicts.append(("bad_value", msg_id))
            else:
                counters.frames += 1
                verdicts.append(("message", msg_id))
    return verdicts, (counters, n - i)


class BoardTarget:
    """One direction of the board codec: a decoder that takes ``accept``."""

    def __init__(self, name: str, accept: frozenset[int], seeds: list[bytes]) -> None:
        self.name = name
        self.accept = accept
        self.seeds = seeds
        self.max_len = 300
        self.fixup: Callable[[bytes, random.Random], bytes] | None = _fix_board
        self.tokens: list[bytes] = [bytes((START_BYTE, 64)), bytes((START_BYTE, 65)), b"b\x00"]
        self._split = random.Random(0)

    def check(self, data: bytes, tally: Tally) -> None:
        decoder = BacaDecoder(self.accept)
        out = decoder.feed(data)
        verdicts, (counters, pending) = reference_scan(data, self.accept)
        got = [
            (m.reason.name.lower(), m.msg_id) if isinstance(m, Rejected) else ("message", m.MSG_ID)
            for m in out
        ]
        if got != verdicts:
            raise PropertyBrokenError(f"verdicts {got} != the protocol's {verdicts}")
        if decoder.counters != counters or decoder.pending != pending:
            raise PropertyBrokenError(f"counters {decoder.counters} != the protocol's {counters}")
        c = decoder.counters
        framed = sum(len(encode(m)) for m in out if not isinstance(m, Rejected))
        if c.garbage_bytes + c.bad_checksum + pending > len(data) or framed > len(data):
            raise PropertyBrokenError(
                f"more bytes accounted for than given: {c}, pending {pending}"
            )
        for m in out:
            if isinstance(m, Rejected):
                tally.refused += 1
                continue
            frame = encode(m)
            if frame not in data or sum(frame[:-1]) & 0xFF != frame[-1]:
                tally.wrong_checksum_accepts += 1
                raise PropertyBrokenError(
                    f"accepted {m!r}, whose frame {frame.hex()} is not in the input"
                )
            tally.accepted += 1
        # the same bytes in pieces give the same
        pieces = BacaDecoder(self.accept)
        again: list[Any] = []
        at = 0
        while at < len(data):
            step = self._split.randrange(1, 40)
            again += pieces.feed(data[at : at + step])
            at += step
        if again != out or pieces.counters != decoder.counters:
            raise PropertyBrokenError("fed in pieces, the same bytes decode differently")


# ---------------------------------------------------------------- MAVLink


def _crc16(data: bytes) -> int:
    """CRC-16/MCRF4XX (X.25), written out: the check does not trust the parsers' own."""
    crc = 0xFFFF
    for b in data:
        tmp = b ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = (crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)
    return crc


def _mavlink_seeds() -> list[bytes]:
    mav = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.robust_parsing = True
    gcs = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    msgs = [
        (mav, mav.attitude_encode(1234, 0.1, -0.2, 3.0, 0.01, 0.02, 0.03)),
        (mav, mav.local_position_ned_encode(99, 1.0, 2.0, -3.0, 0.1, 0.0, 0.0)),
        (mav, mav.attitude_quaternion_encode(55, 1.0, 0.0, 0.0, 0.0, 0, 0, 0)),
        (mav, mav.heartbeat_encode(2, 3, 81, 0, 4)),
        (gcs, gcs.command_long_encode(1, 50, 47100, 0, 12, 1, 0, 0, 0.08, 0.0, 0.24)),
        (gcs, gcs.command_long_encode(1, 50, 511, 0, 54101, 10000, 0, 0, 0, 0, 0)),
        (gcs, gcs.command_int_encode(1, 50, 20, 47100, 0, 0, 12, 0, 0, 0, 80000, 0, 0.24)),
        (gcs, gcs.param_set_encode(1, 50, b"ARM_J1_ZERO", 512.0, 9)),
        (gcs, gcs.param_request_list_encode(1, 50)),
        (gcs, gcs.param_request_read_encode(1, 50, b"TILT_MAX_DEG", -1)),
        (gcs, gcs.payload_arm_target_encode(1000, 1, 50, 20, 0.1, 0.0, 0.25, 0, 0, 0)),
        (gcs, gcs.statustext_encode(4, b"hello")),
        (gcs, gcs.command_ack_encode(47100, 0)),
    ]
    packets = [bytes(m.pack(link)) for link, m in msgs]
    v1 = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    packets.append(bytes(v1.heartbeat_encode(6, 8, 0, 0, 4).pack(v1)))
    return [*packets, packets[0] + packets[1], b"".join(packets[:6])]


_CRC_EXTRA = {msg_id: cls.crc_extra for msg_id, cls in dialect.mavlink_map.items()}


def _fix_mavlink(data: bytes, rng: random.Random) -> bytes:
    """Recompute the CRC of the MAVLink 2 packet at a random 0xFD (length and id as they are)."""
    starts = [i for i, b in enumerate(data) if b == 0xFD]
    if not starts:
        return data
    i = rng.choice(starts)
    if i + 10 > len(data):
        return data
    end = i + 10 + data[i + 1]
    if end + 2 > len(data):
        return data
    msg_id = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
    extra = _CRC_EXTRA.get(msg_id)
    if extra is None:
        return data
    crc = _crc16(data[i + 1 : end] + bytes((extra,)))
    return data[:end] + struct.pack("<H", crc) + data[end + 2 :]


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


class MavlinkTarget:
    """The codec's datagram decoding, its lean reader and pymavlink's parser, side by side."""

    name = "mavlink"

    def __init__(self) -> None:
        self.seeds = _mavlink_seeds()
        self.max_len = 600
        self.fixup: Callable[[bytes, random.Random], bytes] | None = _fix_mavlink
        self.tokens: list[bytes] = [b"\xfd", b"\xfe", b"\xfd\x00\x00\x00"]
        self.codec = MavlinkCodec(1, 50)
        self.table = lean_table(dialect.mavlink_map)

    def check(self, data: bytes, tally: Tally) -> None:
        reference = dialect.MAVLink(None)
        reference.robust_parsing = True
        parsed = [
            m
            for m in reference.parse_buffer(data) or []
            if m.get_type() != "BAD_DATA" and m.get_msgId() in _CRC_EXTRA
        ]
        for m in parsed:
            buf = bytes(m.get_msgbuf())
            if buf not in data:
                raise PropertyBrokenError(
                    f"pymavlink accepted {m.get_type()} not found in the input"
                )
            header = 10 if buf[0] == 0xFD else 6
            body_end = header + buf[1]
            crc = _crc16(buf[1:body_end] + bytes((_CRC_EXTRA[m.get_msgId()],)))
            if crc != (buf[body_end] | buf[body_end + 1] << 8):
                tally.wrong_checksum_accepts += 1
                raise PropertyBrokenError(f"pymavlink accepted {m.get_type()} with a wrong CRC")
        lean = read_datagram(data, self.table)
        if lean is not None:
            mine = [(i, s, c, list(v)) for i, s, c, v in lean]
            theirs = [
                (m.get_msgId(), m.get_srcSystem(), m.get_srcComponent(),
                 [getattr(m, f) for f in m.get_fieldnames()])
                for m in parsed
            ]  # fmt: skip
            if len(parsed) != len(lean) or not _same(mine, theirs):
                raise PropertyBrokenError(f"lean reader {mine} != pymavlink {theirs}")
        codec = self.codec
        c = codec.counters
        before = (c.packets, c.ignored, c.foreign_vehicle_data, c.dropped)
        events = codec.decode(data, packet_boundary=True)
        drops = sum(isinstance(e, LinkDrop) for e in events)
        taken = len(events) - drops
        packets = c.packets - before[0]
        ignored, foreign = c.ignored - before[1], c.foreign_vehicle_data - before[2]
        if taken + ignored + foreign != packets or c.dropped - before[3] != drops:
            raise PropertyBrokenError(
                f"counters do not account for the packets: {taken} events + {ignored} ignored"
                f" + {foreign} foreign != {packets} packets, or {drops} drop events"
            )
        if packets != len(parsed):
            raise PropertyBrokenError(f"the codec took {packets} packets, pymavlink {len(parsed)}")
        tally.accepted += packets
        tally.refused += drops


# ---------------------------------------------------------------- configuration


def _config_seeds() -> list[bytes]:
    whole = dump_toml(default_config(), comments=False)
    sections = ["[" + part for part in whole.split("\n[") if part.strip()]
    sections[0] = sections[0].lstrip("[")
    small = [s.encode() for s in sections]
    return [
        *small,
        (sections[1] + "\n" + sections[5]).encode(),
        b"[control]\ntilt_limit_deg = 25.0\nhold_rate_hz = 10.0\n",
        b'[[region.allowed]]\nname = "a"\nlo = [-0.1, -0.1, 0.0]\nhi = [0.1, 0.1, 0.3]\n',
        b"[arm.j1]\nzero_tick = 500.0\n[mount]\nrpy_deg = [0.0, 180.0, 0.0]\n",
        b"",
    ]


class ConfigTarget:
    """The TOML configuration loader."""

    name = "config"

    def __init__(self) -> None:
        self.seeds = _config_seeds()
        self.defaults = default_config()
        self.round_trip_every = 1
        """Write back and read again every n-th accepted configuration (10 ms each)."""
        self.max_len = 2048
        self.fixup: Callable[[bytes, random.Random], bytes] | None = None
        self.tokens = [
            b"[", b"]", b"[[", b"]]", b"=", b'"', b"\n", b"{", b"}", b",", b"nan", b"inf",
            b"-1e400", b"1e-45", b"3.4e38", b"0x7fffffffffffffff", b"true", b"[arm]\n",
            b"[region]\n", b"a = [[[[[[[[", b"x = {y = {z = {", b"\\u0000", b"'''",
        ]  # fmt: skip

    def check(self, data: bytes, tally: Tally) -> None:
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            text = data.decode("utf-8", errors="replace")
        try:  # over a default configuration made once (making one takes 10 ms)
            config = load_config_text(text, "fuzz.toml", self.defaults)
        except ConfigError:
            tally.refused += 1
            return
        tally.accepted += 1
        if tally.accepted % self.round_trip_every:
            return
        again = load_config_text(dump_toml(config), "dumped.toml")
        if again != config:
            raise PropertyBrokenError(
                "an accepted configuration does not read back equal from its dump"
            )


Target = BoardTarget | MavlinkTarget | ConfigTarget


def all_targets() -> list[Target]:
    """Every parser that takes outside bytes."""
    return [
        BoardTarget("board reports (companion side)", REPORT_IDS, _board_seeds(REPORTS)),
        BoardTarget("board commands (board side)", COMMAND_IDS, _board_seeds(COMMANDS)),
        MavlinkTarget(),
        ConfigTarget(),
    ]


def run(target: Target, inputs: int, seed: int, tally: Tally | None = None) -> Tally:
    """Feed ``inputs`` seeded inputs to ``target``; failures are counted, the first few kept."""
    tally = tally if tally is not None else Tally()
    mutator = Mutator(target.seeds, seed, target.fixup, target.tokens, target.max_len)
    for _ in range(inputs):
        data = mutator.next()
        tally.inputs += 1
        try:
            target.check(data, tally)
        except PropertyBrokenError as v:
            tally.violations += 1
            if len(tally.first_failures) < 5:
                tally.first_failures.append(f"violation: {v} on input {data.hex()}")
        except Exception as exc:  # an escape: the parser raised what it must not
            tally.escapes += 1
            if len(tally.first_failures) < 5:
                tally.first_failures.append(f"escape: {exc!r} on input {data[:200].hex()}")
    return tally
