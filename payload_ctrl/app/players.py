"""Players of a recorded flight: they stand where the live links stand (``MavlinkPort``,
``BoardPort``) and hand the recording back to the process at its recorded times.

``MavlinkPlayer`` plays a .tlog's packets (the arm's own, told by ``scan_tlog``, go aside as
recorded outputs), ``BoardPlayer`` a .board file's (reports to the process, the recorded
commands aside), ``EmulatedBoardPort`` puts the emulated board in the board's place. What the
process sends them is handed on (``on_sent``, ``on_bytes_out``).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from payload_ctrl.app.recording import FROM_BOARD, LOOP_PASS, TO_BOARD, WALL_STEP, BoardRecord
from payload_ctrl.board.framing import BacaDecoder, DecoderCounters, Rejected, encode
from payload_ctrl.board.link import LinkCounters
from payload_ctrl.board.protocol import COMMAND_IDS, REPORT_IDS, Command, InfoRequest
from payload_ctrl.board.reports import Report, StatusReport
from payload_ctrl.mavlink.ids import (
    MAV_AUTOPILOT_INVALID,
    MAV_TYPE_GRIPPER,
    MSG_ID_HEARTBEAT,
    MSG_ID_PAYLOAD_ARM_STATUS,
)
from payload_ctrl.mavlink.lean import sender_of

TimedPacket = tuple[float, bytes]


def header(packet: bytes) -> tuple[int, int, int]:
    """(message id, sender's sysid, sender's compid) of a MAVLink 1 or 2 packet."""
    if packet[0] == 0xFD:
        return packet[7] | packet[8] << 8 | packet[9] << 16, packet[5], packet[6]
    return packet[5], packet[3], packet[4]


class TlogScan(NamedTuple):
    """What a first pass over a .tlog tells: the arm's (sysid, compid) pairs, the time span
    (Unix s: the first and last record, and the earliest and latest, which differ when the
    wall clock stepped back), and the senders that claimed to be the arm and were not taken
    (packets of each: PAYLOAD_ARM_STATUS or the arm's HEARTBEAT)."""

    own: frozenset[tuple[int, int]]
    first_s: float
    last_s: float
    min_s: float
    max_s: float
    claims: dict[tuple[int, int], int]
    compid: int | None
    """The arm's compid the ids were taken with (None: no arm HEARTBEAT in the log)."""
    rivals: frozenset[tuple[int, int]]
    """Ids of ``own`` that sent the arm's HEARTBEAT while another of them did (the arm's own
    sysid changes once, at a latch: one of these is not the arm, and the log cannot say which)."""
    jumps: tuple[tuple[float, float], ...]
    """(Unix s, s) of each step of the records' times back by more than ``JUMP_BACK_S`` or
    forward by more than ``JUMP_FORWARD_S``: the wall clock's, in a format 1 recording."""


JUMP_BACK_S = 1.0
"""Records this much (s) earlier than the one before: the wall clock stepped back (format 1)."""
JUMP_FORWARD_S = 60.0
"""Records this much (s) later than the one before, in a format 1 recording: taken for a wall
clock step forward (the loop writes its status at 10 Hz; a stall this long is not supposed)."""


def scan_tlog(records: Iterable[tuple[int, bytes]], compid: int | None = None) -> TlogScan:
    """The arm's ids and the time span of a .tlog's records (``TlogScan``).

    The arm is who sent a CRC-valid HEARTBEAT of MAV_TYPE_GRIPPER from MAV_AUTOPILOT_INVALID
    with ``compid`` (its sysid changes when it latches the autopilot's, so there may be two);
    when no such HEARTBEAT has ``compid`` (a configuration with another one, or None), the compid
    of the sender with the most of them. A packet with a bad CRC is what arrived, never who
    the arm was; every other sender of the arm's HEARTBEAT or of PAYLOAD_ARM_STATUS is a claim.
    """
    beats: dict[tuple[int, int], int] = {}
    spans: dict[tuple[int, int], list[int]] = {}  # first and last HEARTBEAT (us)
    statuses: dict[tuple[int, int], int] = {}
    first_us = last_us = min_us = max_us = None
    jumps: list[tuple[float, float]] = []
    for time_us, packet in records:
        if first_us is None:
            first_us = min_us = max_us = time_us
        elif _jump_us(time_us - last_us):  # type: ignore[operator]
            jumps.append((time_us / 1e6, (time_us - last_us) / 1e6))  # type: ignore[operator]
        last_us = time_us
        if time_us < min_us:  # type: ignore[operator]
            min_us = time_us
        elif time_us > max_us:  # type: ignore[operator]
            max_us = time_us
        msg_id, sysid, sender_compid = header(packet)
        if msg_id == MSG_ID_HEARTBEAT:
            if _is_arm_heartbeat(packet) and sender_of(packet) is not None:
                ids = (sysid, sender_compid)
                beats[ids] = beats.get(ids, 0) + 1
                span = spans.setdefault(ids, [time_us, time_us])
                span[1] = time_us
        elif msg_id == MSG_ID_PAYLOAD_ARM_STATUS:
            ids = (sysid, sender_compid)
            statuses[ids] = statuses.get(ids, 0) + 1
    arm_compid = compid if any(c == compid for _, c in beats) else None
    if arm_compid is None and beats:
        arm_compid = max(beats.items(), key=lambda item: item[1])[0][1]
    own = frozenset(ids for ids in beats if ids[1] == arm_compid)
    rivals = frozenset(
        a
        for a in own
        for b in own
        if a != b and spans[a][0] <= spans[b][1] and spans[b][0] <= spans[a][1]
    )
    claims: dict[tuple[int, int], int] = {}
    for table in (beats, statuses):
        for ids, n in table.items():
            if ids not in own:
                claims[ids] = claims.get(ids, 0) + n
    if first_us is None or last_us is None or min_us is None or max_us is None:
        nan = math.nan
        return TlogScan(own, nan, nan, nan, nan, claims, arm_compid, rivals, ())
    return TlogScan(
        own,
        first_us / 1e6,
        last_us / 1e6,
        min_us / 1e6,
        max_us / 1e6,
        claims,
        arm_compid,
        rivals,
        tuple(jumps),
    )


def _jump_us(delta_us: int) -> bool:
    """Whether records ``delta_us`` apart are a wall clock step (``TlogScan.jumps``)."""
    return delta_us < -JUMP_BACK_S * 1e6 or delta_us > JUMP_FORWARD_S * 1e6


class Steady:
    """Takes the wall clock's steps (``TlogScan.jumps``) out of a format 1 recording's times: a
    record after one continues from the record before, a microsecond later."""

    def __init__(self) -> None:
        self._shift = 0
        self._last: int | None = None

    def __call__(self, time_us: int) -> int:
        """The record's time (us) without the steps before it."""
        t = time_us + self._shift
        if self._last is not None and _jump_us(t - self._last):
            self._shift += self._last + 1 - t
            t = self._last + 1
        self._last = t
        return t


def steady_tlog(records: Iterable[tuple[int, bytes]]) -> Iterator[tuple[int, bytes]]:
    """(time us, packet) records without the wall clock's steps (``Steady``)."""
    steady = Steady()
    for time_us, packet in records:
        yield steady(time_us), packet


def steady_board(records: Iterable[BoardRecord]) -> Iterator[BoardRecord]:
    """.board records without the wall clock's steps (``Steady``)."""
    steady = Steady()
    for rec in records:
        yield BoardRecord(steady(rec.time_us), rec.direction, rec.data)


def own_senders(
    records: Iterable[tuple[int, bytes]], compid: int | None = None
) -> frozenset[tuple[int, int]]:
    """(sysid, compid) pairs that were the arm in a log (``scan_tlog``)."""
    return scan_tlog(records, compid).own


def _is_arm_heartbeat(packet: bytes) -> bool:
    """HEARTBEAT of type MAV_TYPE_GRIPPER from MAV_AUTOPILOT_INVALID (payload: custom_mode u32,
    type, autopilot, ...)."""
    start = 10 if packet[0] == 0xFD else 6
    payload = packet[start : len(packet) - 2]
    return (
        len(payload) >= 6 and payload[4] == MAV_TYPE_GRIPPER and payload[5] == MAV_AUTOPILOT_INVALID
    )


@dataclass
class MavlinkPlayer:
    """The .tlog's packets by time: the arm's own go to ``on_own`` (recorded outputs), the
    others come back from ``recv`` as inputs when due; what the process sends goes to ``on_sent``.
    """

    packets: Iterator[TimedPacket]
    own: frozenset[tuple[int, int]] = frozenset()
    on_own: Callable[[float, bytes], None] = lambda t, p: None
    on_sent: Callable[[float, bytes], None] = lambda t, p: None
    now: float = -math.inf
    is_datagram: bool = True
    inputs: int = 0
    own_packets: int = 0
    bytes_read: int = 0
    recent_inputs: deque[TimedPacket] = field(default_factory=lambda: deque(maxlen=8))
    _head: TimedPacket | None = None

    def __post_init__(self) -> None:
        self._advance()

    def _advance(self) -> None:
        self._head = next(self.packets, None)

    def fileno(self) -> int | None:
        return None

    def recv(self) -> bytes:
        own = self.own
        while (head := self._head) is not None and head[0] <= self.now:
            self._advance()
            t, packet = head
            self.bytes_read += len(packet) + 8
            if own and header(packet)[1:] in own:
                self.own_packets += 1
                self.on_own(t, packet)
                continue
            self.inputs += 1
            self.recent_inputs.append(head)
            return packet
        return b""

    def send(self, packet: bytes) -> None:
        self.on_sent(self.now, packet)

    def close(self) -> None:
        """Nothing to close."""

    @property
    def next_time(self) -> float:
        return self._head[0] if self._head is not None else math.inf


@dataclass
class BoardPlayer:
    """The .board log by time: FROM_BOARD bytes decode into the reports ``poll`` hands out when
    due, TO_BOARD bytes into the recorded commands (``on_recorded``); ``send`` hands the
    reproduced ones to ``on_sent`` (the same seq may come more than once: the core's re-sends).

    The records are decoded a little ahead (up to the next whole report, from the first
    ``next_time`` or ``poll`` on), so a loop need only wake when a report falls due, not at every
    chunk of bytes the UART gave; ``on_recorded`` is told at that decoding, ``on_bytes_in`` when
    the bytes fall due (as the link tells it when it reads them). Times are the records' (Unix
    us) less ``offset_us``, on the recording process's clock (s); ``next_pass_time`` is the
    time of the next record of any kind but the run's start and end (a pass of the recorded
    loop: format 2 records every pass that handled something).
    """

    records: Iterator[BoardRecord]
    on_recorded: Callable[[float, Command], None] = lambda t, c: None
    on_sent: Callable[[float, Command], None] = lambda t, c: None
    on_bytes_in: Callable[[bytes], None] | None = None
    on_bytes_out: Callable[[bytes], None] | None = None
    counters: LinkCounters = field(default_factory=LinkCounters)
    from_board: BacaDecoder = field(default_factory=lambda: BacaDecoder(REPORT_IDS))
    to_board: BacaDecoder = field(default_factory=lambda: BacaDecoder(COMMAND_IDS))
    offset_us: int = 0
    reports: int = 0
    bytes_from_board: int = 0
    rejected_commands: int = 0
    _due: deque[tuple[float, Report]] = field(default_factory=deque)
    _more: bool = True
    _held: tuple[bytearray, bytearray] = field(default_factory=lambda: (bytearray(), bytearray()))
    _wanted: list[int] = field(default_factory=lambda: [4, 4])
    _passes: deque[float] = field(default_factory=deque)
    _unheard: deque[tuple[float, bytes]] = field(default_factory=deque)
    first_us: int | None = None
    last_us: int = 0
    """Times (Unix us) of the first and the latest record read."""
    _last_time: float = -math.inf

    def _read(self) -> bool:
        """Decode the next record (False: the log has ended, what was held is fed).

        A direction's bytes are held until its decoder can make progress (``wanted``): most UART
        chunks are a byte or two, and feeding them one by one gives the same frames, each at
        the time of the record that completed it, only slower.
        """
        rec = next(self.records, None)
        if rec is None:
            self._more = False
            self._feed_held()
            return False
        time_us, direction, data = rec
        if self.first_us is None:
            self.first_us = time_us
        self.last_us = time_us
        t = (time_us - self.offset_us) / 1e6
        if direction in _PASS_KINDS and (not self._passes or self._passes[-1] != t):
            self._passes.append(t)
        if direction == FROM_BOARD:
            self.bytes_from_board += len(data)
            if self.on_bytes_in is not None:
                self._unheard.append((t, data))
            held = self._held[FROM_BOARD]
            held += data
            if len(held) >= self._wanted[FROM_BOARD]:
                self._feed(FROM_BOARD, t)
        elif direction == TO_BOARD:
            held = self._held[TO_BOARD]
            held += data
            if len(held) >= self._wanted[TO_BOARD]:
                self._feed(TO_BOARD, t)
        return True

    def _fill(self) -> None:
        """Decode records until a report is waiting (or the log has ended)."""
        due = self._due
        while not due and self._read():
            pass

    def _feed_held(self) -> None:
        """Feed what is still held (the log has ended); nothing is left uncounted."""
        last = self._last_time
        for d in (TO_BOARD, FROM_BOARD):
            if self._held[d]:
                self._feed(d, last)

    def _feed(self, direction: int, t: float) -> None:
        self._last_time = t
        data = bytes(self._held[direction])
        self._held[direction].clear()
        if direction == FROM_BOARD:
            decoder = self.from_board
            for item in decoder.feed(data):
                if not isinstance(item, Rejected):  # a rejection is counted (``drops``)
                    self._due.append((t, item))  # type: ignore[arg-type]
        else:
            decoder = self.to_board
            for item in decoder.feed(data):
                if isinstance(item, Rejected):
                    self.rejected_commands += 1
                else:
                    self.on_recorded(t, item)  # type: ignore[arg-type]
        self._wanted[direction] = decoder.wanted

    @property
    def drops(self) -> DecoderCounters:
        return self.from_board.counters

    def fileno(self) -> int | None:
        return None

    def next_deadline(self, now: float) -> float:
        return self.next_time

    def wants_write(self) -> bool:
        return False

    def poll(self, now: float) -> list[Report]:
        out: list[Report] = []
        due = self._due
        if not due and self._more:
            self._fill()
        while due and due[0][0] <= now:
            report = due.popleft()[1]
            self.reports += 1
            if isinstance(report, StatusReport):
                self.counters.statuses += 1
            else:
                self.counters.refusals += 1
            out.append(report)
            if not due and self._more:
                self._fill()
        unheard = self._unheard
        if unheard and self.on_bytes_in is not None:
            while unheard and unheard[0][0] <= now:
                self.on_bytes_in(unheard.popleft()[1])
        return out

    def send(self, command: Command, now: float) -> bool:
        self.counters.commands_sent += 1
        if self.on_bytes_out is not None:  # as the link: every byte written, for the recording
            self.on_bytes_out(encode(command))
        self.on_sent(now, command)
        return True

    def close(self) -> None:
        """Nothing to close."""

    def finish(self) -> None:
        """Read the rest of the log (recorded commands after the last report)."""
        while self._more or self._due:
            self._due.clear()
            self._fill()

    @property
    def next_time(self) -> float:
        """When the next report falls due (decoding on first use: hooks are set by then)."""
        if not self._due and self._more:
            self._fill()
        return self._due[0][0] if self._due else math.inf

    def next_pass_time(self, now: float) -> float:
        """The first recorded pass after ``now`` (inf: none left)."""
        passes = self._passes
        while True:
            while passes and passes[0] <= now:
                passes.popleft()
            if passes or not self._more:
                return passes[0] if passes else math.inf
            self._read()


_PASS_KINDS = frozenset({TO_BOARD, FROM_BOARD, LOOP_PASS, WALL_STEP})
"""Records made in a pass of the loop (the run's start and end markers are not)."""


@dataclass
class EmulatedBoardPort:
    """The emulated board (firmware, servos, magnet) in simulated time, for logs without a .board:
    commands go to it as bytes, its STATUS comes back as reports."""

    on_sent: Callable[[float, Command], None] = lambda t, c: None
    on_bytes_in: Callable[[bytes], None] | None = None
    on_bytes_out: Callable[[bytes], None] | None = None
    counters: LinkCounters = field(default_factory=LinkCounters)
    decoder: BacaDecoder = field(default_factory=lambda: BacaDecoder(REPORT_IDS))
    reports: int = 0
    model: Any = None
    _started: bool = False
    _info_asked: bool = False

    def __post_init__(self) -> None:
        if self.model is None:
            from mcu_emulator.board import BoardModel
            from mcu_emulator.firmware import FirmwareConfig

            config = FirmwareConfig.for_arm()
            self.model = BoardModel(config=config, start_ticks=config.park_ticks)

    @property
    def drops(self) -> DecoderCounters:
        return self.decoder.counters

    def fileno(self) -> int | None:
        return None

    def next_deadline(self, now: float) -> float:
        return float(self.model.next_deadline()) if self._started else now

    def wants_write(self) -> bool:
        return False

    def poll(self, now: float) -> list[Report]:
        if not self._started:
            self._started = True
            self.model.firmware.boot(now)
        data = self.model.advance(now)
        if data and self.on_bytes_in is not None:
            self.on_bytes_in(data)
        out: list[Report] = []
        for item in self.decoder.feed(data):
            if isinstance(item, StatusReport):
                self.counters.statuses += 1
                out.append(item)
                if not self._info_asked:  # as the link: the board answers, what does it drive?
                    self._info_asked = True
                    self.counters.info_requests_sent += 1
                    self._write(encode(InfoRequest()), now)
            elif not isinstance(item, Rejected):
                out.append(item)  # type: ignore[arg-type]
        self.reports += len(out)
        return out

    def send(self, command: Command, now: float) -> bool:
        self.counters.commands_sent += 1
        self._write(encode(command), now)
        self.on_sent(now, command)
        return True

    def _write(self, frame: bytes, now: float) -> None:
        if self.on_bytes_out is not None:  # as the link: every byte written, for the recording
            self.on_bytes_out(frame)
        self.model.receive(frame, now)

    def close(self) -> None:
        """Nothing to close."""
