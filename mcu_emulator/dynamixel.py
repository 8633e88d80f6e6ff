"""Dynamixel Protocol 1.0 packets (ROBOTIS e-Manual), sans-I/O.

Instruction packet ``FF FF ID LEN INSTR P1..PN CHK`` and status packet ``FF FF ID LEN ERR P1..PN
CHK`` share one shape: ``LEN = N + 2`` and ``CHK = ~(ID + LEN + INSTR/ERR + sum(P)) & 0xFF``.
Broadcast id 0xFE; ids 0..253.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import IntEnum, IntFlag

HEADER = b"\xff\xff"
BROADCAST_ID = 0xFE
MAX_ID = 253


class Instruction(IntEnum):
    """Protocol 1.0 instructions an AX-12A knows."""

    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    RESET = 0x06
    SYNC_WRITE = 0x83


class ErrorBit(IntFlag):
    """Status packet error bits."""

    NONE = 0
    INPUT_VOLTAGE = 0x01
    ANGLE_LIMIT = 0x02
    OVERHEATING = 0x04
    RANGE = 0x08
    CHECKSUM = 0x10
    OVERLOAD = 0x20
    INSTRUCTION = 0x40


def checksum(ident: int, length: int, code: int, params: bytes | bytearray) -> int:
    """``~(ID + LEN + INSTR/ERR + sum(params)) & 0xFF``."""
    return ~(ident + length + code + sum(params)) & 0xFF


def encode_packet(ident: int, code: int, params: bytes | bytearray | Sequence[int] = b"") -> bytes:
    """One packet: an instruction (``code`` = instruction) or a status (``code`` = error bits)."""
    p = bytes(params)
    if not 0 <= ident <= BROADCAST_ID or not 0 <= code <= 0xFF or len(p) > 253:
        raise ValueError(f"cannot encode packet id={ident} code={code} with {len(p)} params")
    length = len(p) + 2
    return HEADER + bytes((ident, length, code)) + p + bytes((checksum(ident, length, code, p),))


def encode_sync_write(address: int, rows: Sequence[tuple[int, bytes]]) -> bytes:
    """SYNC_WRITE to the broadcast id: each row ``(id, data)`` with data of one common length."""
    if not rows:
        raise ValueError("SYNC_WRITE needs at least one row")
    size = len(rows[0][1])
    params = bytearray((address, size))
    for ident, data in rows:
        if len(data) != size:
            raise ValueError("SYNC_WRITE rows must have equal lengths")
        params.append(ident)
        params += data
    return encode_packet(BROADCAST_ID, Instruction.SYNC_WRITE, params)


@dataclass(frozen=True, slots=True)
class Packet:
    """A decoded packet; ``checksum_ok`` False when its checksum byte was wrong."""

    ident: int
    code: int
    params: bytes = b""
    checksum_ok: bool = True


@dataclass(slots=True)
class PacketDecoder:
    """Bytes in, packets out; never raises. Packets with a wrong checksum are returned (flagged),
    as a servo answers them with the checksum error bit; ``garbage_bytes`` counts skipped bytes."""

    garbage_bytes: int = 0
    bad_checksum: int = 0
    _buf: bytearray = field(default_factory=bytearray)

    def feed(self, data: bytes | bytearray) -> list[Packet]:
        buf = self._buf
        buf += data
        out: list[Packet] = []
        i, n = 0, len(buf)
        while True:
            j = buf.find(HEADER, i)
            if j < 0:
                # keep a trailing 0xFF: it may be the first header byte
                keep = n - 1 if n > i and buf[n - 1] == 0xFF else n
                self.garbage_bytes += keep - i
                i = keep
                break
            self.garbage_bytes += j - i
            i = j
            # FF FF FF ...: the id cannot be 0xFF, so the header is the last two FFs
            if n - i >= 3 and buf[i + 2] == 0xFF:
                self.garbage_bytes += 1
                i += 1
                continue
            if n - i < 4:
                break
            length = buf[i + 3]
            if length < 2:
                self.garbage_bytes += 2
                i += 2
                continue
            end = i + 4 + length
            if end > n:
                break
            ident, code = buf[i + 2], buf[i + 4]
            params = bytes(buf[i + 5 : end - 1])
            ok = checksum(ident, length, code, params) == buf[end - 1]
            if not ok:
                self.bad_checksum += 1
            out.append(Packet(ident, code, params, ok))
            i = end
        del buf[:i]
        return out
