"""Recording: every MAVLink packet in and out into a .tlog, every board frame into a .board log.

``.tlog`` is the format MAVLink tools read (MAVProxy, mavlogdump.py, MAVExplorer): records of an
8-byte big-endian timestamp (microseconds since the Unix epoch) followed by one raw MAVLink packet.
Packets in both directions go in, as MAVProxy writes them; the packet's own sysid/compid say who
sent it.

``.board`` sits beside it, one record a frame exchanged with the board::

    uint64 BE  timestamp, microseconds since the Unix epoch
    uint8      direction: 0 = companion to board, 1 = board to companion
    uint16 BE  length N
    N bytes    the raw bytes as written to or read from the UART

Both files are flushed to the operating system at least every ``flush_interval_s`` (default 1 s),
so killing the process loses at most about a second; ``close`` flushes everything.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

TO_BOARD = 0
FROM_BOARD = 1
_TLOG_HEADER = struct.Struct(">Q")
_BOARD_HEADER = struct.Struct(">QBH")


@dataclass(frozen=True, slots=True)
class BoardRecord:
    """One board log record: Unix time (us), direction and the raw bytes."""

    time_us: int
    direction: int
    data: bytes


class Recorder:
    """Appends to ``<stem>.tlog`` and ``<stem>.board``; flushes at least every interval.

    Parameters
    ----------
    stem:
        Path without suffix, e.g. ``logs/flight-001``; parent folders are created.
    flush_interval_s:
        Longest time (s) data may wait in this process's buffers.
    """

    def __init__(self, stem: Path, flush_interval_s: float = 1.0) -> None:
        stem.parent.mkdir(parents=True, exist_ok=True)
        self.tlog_path = stem.with_suffix(".tlog")
        self.board_path = stem.with_suffix(".board")
        self._tlog: BinaryIO = open(self.tlog_path, "ab")  # noqa: SIM115 - closed in close()
        self._board: BinaryIO = open(self.board_path, "ab")  # noqa: SIM115
        self._interval_s = flush_interval_s
        self._last_flush_s = 0.0
        self.mavlink_records = 0
        self.board_records = 0

    def mavlink(self, unix_s: float, packet: bytes) -> None:
        """Record one MAVLink packet (either direction) at Unix time ``unix_s``."""
        self._tlog.write(_TLOG_HEADER.pack(int(unix_s * 1e6)) + packet)
        self.mavlink_records += 1
        self._maybe_flush(unix_s)

    def board(self, unix_s: float, direction: int, data: bytes) -> None:
        """Record bytes written to (``TO_BOARD``) or read from (``FROM_BOARD``) the board."""
        self._board.write(_BOARD_HEADER.pack(int(unix_s * 1e6), direction, len(data)) + data)
        self.board_records += 1
        self._maybe_flush(unix_s)

    def _maybe_flush(self, unix_s: float) -> None:
        if unix_s - self._last_flush_s >= self._interval_s:
            self.flush(unix_s)

    def flush(self, unix_s: float) -> None:
        """Hand everything buffered to the operating system."""
        self._tlog.flush()
        self._board.flush()
        self._last_flush_s = unix_s

    def close(self) -> None:
        """Flush and close both files."""
        self._tlog.close()
        self._board.close()


def read_board_log(path: Path) -> Iterator[BoardRecord]:
    """The records of a .board file; a truncated last record (a kill mid-write) is skipped."""
    data = path.read_bytes()
    offset = 0
    size = _BOARD_HEADER.size
    while offset + size <= len(data):
        time_us, direction, length = _BOARD_HEADER.unpack_from(data, offset)
        end = offset + size + length
        if end > len(data):
            return
        yield BoardRecord(time_us, direction, data[offset + size : end])
        offset = end


def read_tlog(path: Path) -> Iterator[tuple[int, bytes]]:
    """(time_us, packet) records of a .tlog written by ``Recorder``.

    The recorder keeps what arrived, framed by ``split_mavlink``: MAVLink 2 (0xFD) and MAVLink 1
    (0xFE) packets, checked or not, so both framings are read back; a record that starts with
    neither cannot be framed and ends the reading.
    """
    data = path.read_bytes()
    offset = 0
    while offset + 8 < len(data):
        (time_us,) = _TLOG_HEADER.unpack_from(data, offset)
        start = offset + 8
        size = _packet_size(data, start)
        if size is None or start + size > len(data):
            return
        yield time_us, data[start : start + size]
        offset = start + size


def _packet_size(buffer: bytes, i: int) -> int | None:
    """Length of the packet framed at ``buffer[i]`` (None: no packet start, or cut short)."""
    n = len(buffer)
    magic = buffer[i]
    if magic == 0xFD:
        return 12 + buffer[i + 1] + (13 if buffer[i + 2] & 0x01 else 0) if i + 3 <= n else None
    if magic == 0xFE:
        return 8 + buffer[i + 1] if i + 2 <= n else None
    return None


def split_mavlink(buffer: bytes) -> tuple[list[bytes], bytes, int]:
    """Cut a byte stream into whole MAVLink packets (v1 0xFE and v2 0xFD framing).

    Returns ``(packets, remainder, skipped)``: the complete packets, the bytes of a packet not yet
    complete (to prepend to the next chunk), and how many bytes were not a packet start.
    No checksum is checked here: the codec does that; the recording keeps what arrived.
    """
    packets: list[bytes] = []
    skipped = 0
    i = 0
    n = len(buffer)
    while i < n:
        if buffer[i] not in (0xFD, 0xFE):
            i += 1
            skipped += 1
            continue
        size = _packet_size(buffer, i)
        if size is None or i + size > n:
            break
        packets.append(bytes(buffer[i : i + size]))
        i += size
    return packets, bytes(buffer[i:]), skipped
