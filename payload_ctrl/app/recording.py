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

Both files are flushed to the operating system at least every ``flush_interval_s`` (default 1 s)
of the monotonic clock, so killing the process loses at most about that; ``close`` flushes
everything. The wall clock only stamps the records: a wall clock stepped back (NTP, a GPS fix, an
operator's ``date``) or forward changes no flush.

A disk that fills up or turns read-only while the process runs never stops it: a write or flush
that fails is counted (``lost_writes``) and its reason kept (``error``) for the process to report;
recording goes on trying, so it resumes when there is room again.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO, NamedTuple

from mypy_extensions import mypyc_attr

from payload_ctrl.errors import InvalidInputError

TO_BOARD = 0
FROM_BOARD = 1
_TLOG_HEADER = struct.Struct(">Q")
_BOARD_HEADER = struct.Struct(">QBH")


class BoardRecord(NamedTuple):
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
        Longest time (s, of ``clock``) data may wait in this process's buffers; a record
        written after it has passed flushes, and so does ``flush_if_due`` (the loop calls it).
    clock:
        Monotonic time (s) that paces the flushes; never the wall clock of the records.
    """

    def __init__(
        self,
        stem: Path,
        flush_interval_s: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        stem.parent.mkdir(parents=True, exist_ok=True)
        self.tlog_path = stem.with_suffix(".tlog")
        self.board_path = stem.with_suffix(".board")
        self._tlog: BinaryIO = open(self.tlog_path, "ab")  # noqa: SIM115 - closed in close()
        self._board: BinaryIO = open(self.board_path, "ab")  # noqa: SIM115
        self._interval_s = flush_interval_s
        self._clock = clock
        self._last_flush_s = -math.inf
        self.mavlink_records = 0
        self.board_records = 0
        self.lost_writes = 0
        """Writes and flushes that failed (a failed flush may lose several records)."""
        self.error = ""
        """The reason of the latest failed write, e.g. "No space left on device"."""

    def mavlink(self, unix_s: float, packet: bytes) -> None:
        """Record one MAVLink packet (either direction) at Unix time ``unix_s``."""
        if self._write(self._tlog, _TLOG_HEADER.pack(int(unix_s * 1e6)) + packet):
            self.mavlink_records += 1
        self.flush_if_due()

    def board(self, unix_s: float, direction: int, data: bytes) -> None:
        """Record bytes written to (``TO_BOARD``) or read from (``FROM_BOARD``) the board."""
        header = _BOARD_HEADER.pack(int(unix_s * 1e6), direction, len(data))
        if self._write(self._board, header + data):
            self.board_records += 1
        self.flush_if_due()

    def _write(self, file: BinaryIO, data: bytes) -> bool:
        try:
            file.write(data)
        except OSError as err:
            self._failed(err)
            return False
        return True

    def _failed(self, err: OSError) -> None:
        self.lost_writes += 1
        self.error = err.strerror or str(err)

    def flush_if_due(self) -> None:
        """Flush when ``flush_interval_s`` of the clock has passed since the last flush."""
        if self._clock() - self._last_flush_s >= self._interval_s:
            self.flush()

    def flush(self) -> None:
        """Hand everything buffered to the operating system (a failure is counted)."""
        self._last_flush_s = self._clock()
        for file in (self._tlog, self._board):
            try:
                file.flush()
            except OSError as err:
                self._failed(err)

    def close(self) -> None:
        """Flush and close both files (a failure is counted)."""
        for file in (self._tlog, self._board):
            try:
                file.close()
            except OSError as err:
                self._failed(err)


READ_CHUNK = 1 << 20
"""Bytes read from a log file at a time: the readers' memory does not grow with the file."""
_EARLIEST_US = 946_684_800_000_000
"""2000-01-01 in Unix microseconds: a record stamped earlier is not one of ours (nor MAVProxy's)."""
_LATEST_US = 4_102_444_800_000_000
"""2100-01-01 in Unix microseconds."""


# a Python class in the compiled copy (tools/native.py): its base is one
@mypyc_attr(native_class=False)
class LogError(InvalidInputError):
    """A recording that cannot be read as what it claims to be.

    The message names the file, the byte offset and record number, and what is wrong there;
    ``offset`` is that byte offset (None when the whole file is at fault).
    """

    def __init__(self, path: Path, text: str, offset: int | None = None) -> None:
        where = f" at byte {offset}" if offset is not None else ""
        super().__init__(f"{path}{where}: {text}")
        self.path = path
        self.offset = offset


def _chunks(path: Path, chunk_size: int) -> Iterator[bytes]:
    """The bytes of ``path`` in pieces of ``chunk_size``."""
    with open(path, "rb") as f:
        while chunk := f.read(chunk_size):
            yield chunk


def _cut_short(error: LogError, on_truncated: Callable[[LogError], None] | None) -> None:
    """A truncated last record: raise, or tell ``on_truncated`` and end the reading there."""
    if on_truncated is None:
        raise error
    on_truncated(error)


def _truncated(path: Path, offset: int, need: int, have: int, records: int) -> LogError:
    return LogError(
        path,
        f"truncated: record {records} needs {need} bytes, the file ends {have} bytes into it "
        f"(cut short, e.g. by a power loss; {records} whole records before it)",
        offset,
    )


def iter_board_log(
    path: Path,
    *,
    strict: bool = True,
    on_truncated: Callable[[LogError], None] | None = None,
    chunk_size: int = READ_CHUNK,
) -> Iterator[BoardRecord]:
    """The records of a .board file, read in chunks.

    ``strict``: an empty file, a record whose direction is neither 0 nor 1 or whose time is not
    a plausible Unix time (foreign or damaged), and a truncated last record raise ``LogError``
    naming where and what (a truncated end goes to ``on_truncated`` instead, when given, and the
    whole records before it are read). Not strict (a file still being written, a kill
    mid-write; times are not checked): the reading ends quietly at the first record that is cut
    short or does not parse.
    """
    size = _BOARD_HEADER.size
    buf = b""
    base = 0  # file offset of buf[0]
    records = 0
    for chunk in _chunks(path, chunk_size):
        buf = buf + chunk if buf else chunk
        pos = 0
        n = len(buf)
        while pos + size <= n:
            time_us, direction, length = _BOARD_HEADER.unpack_from(buf, pos)
            if direction > FROM_BOARD or not length:
                if not strict:
                    return
                raise _bad_board_record(path, base + pos, records, time_us, direction, length)
            if strict and not _EARLIEST_US <= time_us < _LATEST_US:
                raise _bad_board_record(path, base + pos, records, time_us, direction, length)
            end = pos + size + length
            if end > n:
                break
            yield BoardRecord(time_us, direction, buf[pos + size : end])
            records += 1
            pos = end
        base += pos
        buf = buf[pos:]
    if strict and buf:
        need = size + _BOARD_HEADER.unpack_from(buf)[2] if len(buf) >= size else size
        _cut_short(_truncated(path, base, need, len(buf), records), on_truncated)
    if strict and records == 0:
        raise LogError(path, "empty: no board record in it")


def _bad_board_record(
    path: Path, offset: int, records: int, time_us: int, direction: int, length: int
) -> LogError:
    what = "not a .board file" if records == 0 else f"damaged: record {records}"
    if direction > FROM_BOARD:
        why = f"direction {direction} is neither 0 (to the board) nor 1 (from the board)"
    elif not length:
        why = "a record of 0 bytes"
    else:
        why = f"time {time_us} us is not a Unix time of 2000-2100"
    return LogError(path, f"{what}: {why}", offset)


def read_board_log(path: Path) -> Iterator[BoardRecord]:
    """The records of a .board file; a truncated last record (a kill mid-write) is skipped."""
    return iter_board_log(path, strict=False)


def iter_tlog(
    path: Path,
    *,
    strict: bool = True,
    on_truncated: Callable[[LogError], None] | None = None,
    chunk_size: int = READ_CHUNK,
) -> Iterator[tuple[int, bytes]]:
    """(time_us, packet) records of a .tlog, read in chunks.

    The recorder keeps what arrived, framed by ``split_mavlink``: MAVLink 2 (0xFD) and MAVLink 1
    (0xFE) packets, checked or not, so both framings are read back. ``strict``: an empty file, a
    record that starts no packet or whose time is not a plausible Unix time (foreign or damaged:
    the framing is lost from there on), and a truncated last record raise ``LogError`` naming
    where and what (a truncated end goes to ``on_truncated`` instead, when given). Not strict: the
    reading ends quietly there.
    """
    buf = b""
    base = 0
    records = 0
    for chunk in _chunks(path, chunk_size):
        buf = buf + chunk if buf else chunk
        pos = 0
        n = len(buf)
        while pos + 11 <= n:  # a timestamp and the longest packet header prefix we read
            start = pos + 8
            magic = buf[start]
            if magic == 0xFD:
                end = start + 12 + buf[start + 1] + (13 if buf[start + 2] & 0x01 else 0)
            elif magic == 0xFE:
                end = start + 8 + buf[start + 1]
            else:
                if not strict:
                    return
                raise _bad_tlog_record(
                    path,
                    base + pos,
                    records,
                    f"byte {base + start} is "
                    f"0x{magic:02X}, not a MAVLink packet start (0xFD, 0xFE)",
                )
            time_us = _TLOG_HEADER.unpack_from(buf, pos)[0]
            if strict and not _EARLIEST_US <= time_us < _LATEST_US:
                raise _bad_tlog_record(
                    path, base + pos, records, f"time {time_us} us is not a Unix time of 2000-2100"
                )
            if end > n:
                break
            yield time_us, buf[start:end]
            records += 1
            pos = end
        base += pos
        buf = buf[pos:]
    if strict and buf:
        _cut_short(_truncated(path, base, _tlog_record_size(buf), len(buf), records), on_truncated)
    if strict and records == 0:
        raise LogError(path, "empty: no MAVLink record in it")


def _tlog_record_size(buf: bytes) -> int:
    """The size of the record at ``buf[0]`` as far as its first bytes tell (at least 8 + 8)."""
    size = _packet_size(buf, 8) if len(buf) > 8 else None
    return 8 + size if size is not None else 16


def _bad_tlog_record(path: Path, offset: int, records: int, why: str) -> LogError:
    what = "not a .tlog file" if records == 0 else f"damaged: record {records}"
    return LogError(path, f"{what}: {why}", offset)


def read_tlog(path: Path) -> Iterator[tuple[int, bytes]]:
    """(time_us, packet) records of a .tlog written by ``Recorder`` (or MAVProxy, QGroundControl,
    Mission Planner); reading ends quietly at a record cut short or that does not parse."""
    return iter_tlog(path, strict=False)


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
