"""The board wire protocol's frames: MRS BaCa framing (docs/board-protocol.md).

Sans-I/O and shared by both ends: ``encode(msg)`` turns a message into the bytes of one frame;
``BacaDecoder.feed(data)`` turns any byte string into messages and ``Rejected`` notes. A frame is
``'b' | size | id | payload | checksum`` where ``size`` counts the id byte and the payload and
``checksum`` is the low 8 bits of the sum of every byte before it, ``'b'`` included.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass
from enum import IntEnum

from payload_ctrl.board.protocol import (
    ArmCommand,
    Command,
    InfoRequest,
    LimitCommand,
    MagnetCommand,
    MsgId,
    ParkCommand,
    Ping,
    RefusalReason,
)
from payload_ctrl.board.reports import InfoReport, RefusalReport, Report, StatusReport
from payload_ctrl.core.events import NO_SEQ
from payload_ctrl.errors import InvalidInputError

START_BYTE = 0x62
"""ASCII ``'b'``: every BaCa frame starts with it."""
MAX_SIZE = 64
"""Largest ``size`` byte this protocol accepts (our longest frame has 33); a larger one is taken
for garbage, so a stray ``'b'`` never makes the decoder wait for up to 255 bytes."""


class DropReason(IntEnum):
    """Why the decoder dropped a candidate frame (also the board's refusal reason)."""

    BAD_CHECKSUM = RefusalReason.BAD_CHECKSUM
    UNKNOWN_ID = RefusalReason.UNKNOWN_ID
    BAD_LENGTH = RefusalReason.BAD_LENGTH
    BAD_VALUE = RefusalReason.BAD_VALUE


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
_SEQ_IDS = frozenset({MsgId.ARM_COMMAND, MsgId.PARK, MsgId.MAGNET, MsgId.LIMIT})
"""Commands whose first two payload bytes are their sequence number."""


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
