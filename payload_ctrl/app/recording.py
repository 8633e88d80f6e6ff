"""Recording: every MAVLink packet in and out into a .tlog, every board frame into a .board log.

``.tlog`` is the format MAVLink tools read (MAVProxy, mavlogdump.py, MAVExplorer): records of an
8-byte big-endian timestamp (microseconds since the Unix epoch) followed by one raw MAVLink packet.
Packets in both directions go in, as MAVProxy writes them; the packet's own sysid/compid say who
sent it.

``.board`` sits beside it, one record a frame exchanged with the board::

    uint64 BE  timestamp, microseconds since the Unix epoch
    uint8      direction: 0 = companion to board, 1 = board to companion (2-5: markers, below)
    uint16 BE  length N
    N bytes    the raw bytes as written to or read from the UART

Every record's time is the time of the loop's pass that wrote it, the clock reading the process
handed to the core then, on the Unix scale: ``round(now * 1e6)`` plus the run's offset of the
wall clock from the process's clock, taken once at the start. The times are monotonic within a
run, whatever the wall clock does, and the replay gets back each pass's ``now`` exactly (the
process's ``now`` is a whole number of microseconds). Format 2 adds markers to the .board file
(records of directions 2-5; the .tlog stays a plain tlog):

- ``RUN_START`` (2) opens each run of the process: JSON with ``format`` (2), ``offset_us``, the
  .tlog's size at the start (``tlog_offset``: where this run's packets begin), the process id,
  the boot id and the MAVLink ids;
- ``LOOP_PASS`` (3): a pass of the loop that handled something but wrote no other record at its
  time (a timer's, e.g. the 10 Hz status snapshot), so that every pass that did something is
  in the recording;
- ``WALL_STEP`` (4): the wall clock stepped (NTP, a GPS fix, ``date``) by the int64 BE number of
  microseconds it holds; the times go on with the monotonic clock;
- ``RUN_END`` (5): the run stopped cleanly (its absence: killed, or a power loss).

A .board without ``RUN_START`` is format 1 (stamped by the wall clock as each record was made).

Both files are flushed to the operating system at least every ``flush_interval_s`` (default 1 s)
of the monotonic clock, so killing the process loses at most about that; ``close`` flushes
everything. A wall clock stepped back (NTP, a GPS fix, an operator's ``date``) or forward changes
no flush and no time stamp.

A disk that fills up or turns read-only while the process runs never stops it: a write or flush
that fails is counted (``lost_writes``) and its reason kept (``error``) for the process to report;
recording goes on trying, so it resumes when there is room again.
"""

from __future__ import annotations

import json
import math
import struct
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, NamedTuple

from mypy_extensions import mypyc_attr

from payload_ctrl.errors import InvalidInputError

TO_BOARD = 0
FROM_BOARD = 1
RUN_START = 2
LOOP_PASS = 3
WALL_STEP = 4
RUN_END = 5
MARKERS = frozenset({RUN_START, LOOP_PASS, WALL_STEP, RUN_END})
"""The .board directions that are markers of the process, not bytes of the UART."""
FORMAT = 2
"""The recording's format (``RUN_START``'s ``format``; a .board without one is format 1)."""
_TLOG_HEADER = struct.Struct(">Q")
_BOARD_HEADER = struct.Struct(">QBH")
_STEP = struct.Struct(">q")
_MARK = b"\x00"
"""The body of a marker that carries nothing (a record is never empty)."""


def to_us(seconds: float) -> int:
    """Whole microseconds nearest to ``seconds``."""
    return round(seconds * 1e6)


def wall_step_us(data: bytes) -> int:
    """The step (us, + forward) a ``WALL_STEP`` marker holds."""
    return int(_STEP.unpack(data)[0])


def run_info(data: bytes) -> dict[str, Any]:
    """What a ``RUN_START`` marker holds (an unreadable one: ``{}``)."""
    try:
        info = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        return {}
    return info if isinstance(info, dict) else {}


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

    Records are stamped with the time they are given (s, the process's clock) plus the run's
    offset (``start_run``; 0 before it: times given on the Unix scale).
    """

    def __init__(
        self,
        stem: Path,
        flush_interval_s: float,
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
        self.offset_us = 0
        """Added to ``round(time * 1e6)`` to stamp a record (the run's wall clock offset)."""
        self._last_stamp_us: int | None = None
        self._running = False
        self.mavlink_records = 0
        self.board_records = 0
        self.lost_writes = 0
        """Writes and flushes that failed (a failed flush may lose several records)."""
        self.error = ""
        """The reason of the latest failed write, e.g. "No space left on device"."""

    def start_run(self, now: float, wall_s: float, info: dict[str, Any]) -> None:
        """Open a run: from now on records are stamped ``now`` plus the offset of ``wall_s``
        (the wall clock read at ``now``, s) from ``now``; a ``RUN_START`` marker says so, with
        ``info`` (JSON values) and where this run's .tlog packets begin."""
        self.offset_us = to_us(wall_s) - to_us(now)
        body = {
            "format": FORMAT,
            "offset_us": self.offset_us,
            "tlog_offset": self._tlog.tell(),
            **info,
        }
        self._running = True
        self.board(now, RUN_START, json.dumps(body, sort_keys=True).encode("utf-8"))

    def _stamp(self, now: float) -> int:
        stamp = to_us(now) + self.offset_us
        self._last_stamp_us = stamp
        return stamp

    def mavlink(self, now: float, packet: bytes) -> None:
        """Record one MAVLink packet (either direction) at ``now`` (s)."""
        if self._write(self._tlog, _TLOG_HEADER.pack(self._stamp(now)) + packet):
            self.mavlink_records += 1
        self.flush_if_due()

    def board(self, now: float, direction: int, data: bytes) -> None:
        """Record bytes written to (``TO_BOARD``) or read from (``FROM_BOARD``) the board, or a
        marker's body (``MARKERS``)."""
        header = _BOARD_HEADER.pack(self._stamp(now), direction, len(data))
        if self._write(self._board, header + data):
            self.board_records += 1
        self.flush_if_due()

    def mark_pass(self, now: float) -> None:
        """A pass of the loop at ``now`` handled something: a ``LOOP_PASS`` marker, unless a
        record already has its time."""
        if self._last_stamp_us != to_us(now) + self.offset_us:
            self.board(now, LOOP_PASS, _MARK)

    def mark_wall_step(self, now: float, step_s: float) -> None:
        """The wall clock stepped by ``step_s`` (s, + forward) just before ``now``."""
        self.board(now, WALL_STEP, _STEP.pack(to_us(step_s)))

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
        # now >= last + interval, not now - last >= interval: float addition is monotonic, so a
        # record stamped t >= last is flushed once now >= t + interval, to the last bit
        if self._clock() >= self._last_flush_s + self._interval_s:
            self.flush()

    def flush(self) -> None:
        """Hand everything buffered to the operating system (a failure is counted)."""
        self._last_flush_s = self._clock()
        for file in (self._tlog, self._board):
            try:
                file.flush()
            except OSError as err:
                self._failed(err)

    def close(self, now: float | None = None) -> None:
        """End the run (a ``RUN_END`` marker at ``now``, s, when one was started), flush and
        close both files (a failure is counted)."""
        if self._running and now is not None:
            self._running = False
            self.board(now, RUN_END, _MARK)
        for file in (self._tlog, self._board):
            try:
                file.close()
            except OSError as err:
                self._failed(err)


def boot_id() -> str:
    """This boot's id (Linux), or "" where there is none: tells runs after a reboot apart."""
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text(encoding="ascii").strip()
    except OSError:
        return ""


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


def _chunks(
    path: Path, chunk_size: int, start: int = 0, stop: int | None = None
) -> Iterator[bytes]:
    """The bytes of ``path`` from offset ``start`` to ``stop`` (None: the end) in pieces of
    ``chunk_size``."""
    with open(path, "rb") as f:
        f.seek(start)
        left = math.inf if stop is None else stop - start
        while left > 0 and (chunk := f.read(int(min(chunk_size, left)))):
            left -= len(chunk)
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
    markers: bool = False,
    start: int = 0,
    stop: int | None = None,
) -> Iterator[BoardRecord]:
    """The records of a .board file, read in chunks: the UART's bytes, and the process's
    markers too when ``markers`` (``MARKERS``); from byte ``start`` to ``stop`` (a run).

    ``strict``: an empty file, a record whose direction is none of 0-5 or whose time is not
    a plausible Unix time (foreign or damaged), and a truncated last record raise ``LogError``
    naming where and what (a truncated end goes to ``on_truncated`` instead, when given, and the
    whole records before it are read). Not strict (a file still being written, a kill
    mid-write; times are not checked): the reading ends quietly at the first record that is cut
    short or does not parse.
    """
    for _, record in board_records(path, strict, on_truncated, chunk_size, start, stop):
        if markers or record.direction <= FROM_BOARD:
            yield record


def board_records(
    path: Path,
    strict: bool = True,
    on_truncated: Callable[[LogError], None] | None = None,
    chunk_size: int = READ_CHUNK,
    start: int = 0,
    stop: int | None = None,
) -> Iterator[tuple[int, BoardRecord]]:
    """(byte offset, record) of every record of a .board file, markers included
    (``iter_board_log``)."""
    size = _BOARD_HEADER.size
    buf = b""
    base = start  # file offset of buf[0]
    records = 0
    for chunk in _chunks(path, chunk_size, start, stop):
        buf = buf + chunk if buf else chunk
        pos = 0
        n = len(buf)
        while pos + size <= n:
            time_us, direction, length = _BOARD_HEADER.unpack_from(buf, pos)
            if direction > RUN_END or not length:
                if not strict:
                    return
                raise _bad_board_record(path, base + pos, records, time_us, direction, length)
            if strict and not _EARLIEST_US <= time_us < _LATEST_US:
                raise _bad_board_record(path, base + pos, records, time_us, direction, length)
            end = pos + size + length
            if end > n:
                break
            yield base + pos, BoardRecord(time_us, direction, buf[pos + size : end])
            records += 1
            pos = end
        base += pos
        buf = buf[pos:]
    if strict and buf:
        need = size + _BOARD_HEADER.unpack_from(buf)[2] if len(buf) >= size else size
        _cut_short(_truncated(path, base, need, len(buf), records), on_truncated)
    if strict and records == 0 and start == 0:
        raise LogError(path, "empty: no board record in it")


@dataclass
class RecordedRun:
    """One run of the process in a recording (``find_runs``): where its records are in both
    files (byte ranges; ``None``: to the end) and what it said of itself."""

    tlog_start: int
    tlog_stop: int | None
    board_start: int
    board_stop: int | None
    info: dict[str, Any]
    """Its ``RUN_START`` marker's JSON (empty: format 1, stamped by the wall clock)."""
    ended: bool = False
    """It stopped cleanly (``RUN_END``); else it was killed, lost its power, or is format 1."""
    wall_steps: list[tuple[int, int]] = field(default_factory=list)
    """(time us, step us) of each wall clock step it marked."""
    board_records: int = 0
    first_us: int | None = None
    last_us: int | None = None
    """Times (Unix us) of its first and last .board record, markers included."""

    @property
    def format(self) -> int:
        """2: its records are stamped by the loop's passes; 1: by the wall clock."""
        return int(self.info.get("format", 2)) if self.info else 1

    @property
    def offset_us(self) -> int:
        """Record time less this is the process's clock (us)."""
        return int(self.info.get("offset_us", 0))


def find_runs(
    tlog: Path, board: Path | None, on_truncated: Callable[[LogError], None] | None = None
) -> list[RecordedRun]:
    """The runs of the process in the recording at ``tlog`` and ``board`` (None: no .board):
    one per ``RUN_START`` marker, and the format 1 records before the first (one run); a
    ``LogError`` when a marker places a run outside the .tlog."""
    if board is None:
        return [RecordedRun(0, None, 0, None, {})]
    runs: list[RecordedRun] = []
    current = RecordedRun(0, None, 0, None, {})
    for offset, rec in board_records(board, on_truncated=on_truncated):
        if rec.direction == RUN_START:
            info = run_info(rec.data)
            start = info.get("tlog_offset")
            if not isinstance(start, int) or start < 0:
                raise LogError(board, "damaged: a run's start marker does not say where", offset)
            if current.board_records:
                current.board_stop = offset
                current.tlog_stop = start
                runs.append(current)
            current = RecordedRun(start, None, offset, None, info)
        elif rec.direction == RUN_END:
            current.ended = True
        elif rec.direction == WALL_STEP:
            current.wall_steps.append((rec.time_us, wall_step_us(rec.data)))
        current.board_records += 1
        if current.first_us is None:
            current.first_us = rec.time_us
        current.last_us = rec.time_us
    runs.append(current)
    if runs[0].info and runs[0].tlog_start > 0:  # .tlog packets of a run without .board records
        runs.insert(0, RecordedRun(0, runs[0].tlog_start, 0, 0, {}))
    size = tlog.stat().st_size
    for k, run in enumerate(runs):
        stop = size if run.tlog_stop is None else run.tlog_stop
        if not run.tlog_start <= stop <= size:
            raise LogError(
                board,
                f"foreign: its run {k + 1} begins at byte {run.tlog_start} of {tlog}, which has"
                f" {size}: not the same flight",
                run.board_start,
            )
    return runs


def _bad_board_record(
    path: Path, offset: int, records: int, time_us: int, direction: int, length: int
) -> LogError:
    what = "not a .board file" if records == 0 else f"damaged: record {records}"
    if direction > RUN_END:
        why = (
            f"direction {direction} is none of 0 (to the board), 1 (from the board) and the "
            "markers 2-5"
        )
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
    start: int = 0,
    stop: int | None = None,
) -> Iterator[tuple[int, bytes]]:
    """(time_us, packet) records of a .tlog, read in chunks.

    The recorder keeps what arrived, framed by ``split_mavlink``: MAVLink 2 (0xFD) and MAVLink 1
    (0xFE) packets, checked or not, so both framings are read back. ``strict``: an empty file, a
    record that starts no packet or whose time is not a plausible Unix time (foreign or damaged:
    the framing is lost from there on), and a truncated last record raise ``LogError`` naming
    where and what (a truncated end goes to ``on_truncated`` instead, when given). Not strict: the
    reading ends quietly there. ``start``, ``stop``: the byte range to read (a run's).
    """
    buf = b""
    base = start
    records = 0
    for chunk in _chunks(path, chunk_size, start, stop):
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
    if strict and records == 0 and start == 0:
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
