"""Log replay: a recorded flight fed through the unchanged process, offline and in simulated time.

The players stand where the live transports stand (``MavlinkPort``, ``BoardPort``): what other
systems sent (the .tlog's packets not from our component) and what the board sent (the .board
log's FROM_BOARD frames) come back at their recorded times; what the process sends is collected.
Time advances from record to record, with the loop's timer step in between, so a replay is
deterministic: the same log and configuration give the same decisions, run after run. Comparing
them with what was recorded shows what a changed configuration or a newer controller would have
done on that flight.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from payload_ctrl.app.process import Endpoints, PayloadProcess
from payload_ctrl.app.recording import FROM_BOARD, TO_BOARD, read_board_log, read_tlog
from payload_ctrl.board.link import LinkCounters
from payload_ctrl.board.protocol import (
    COMMAND_IDS,
    REPORT_IDS,
    ArmCommand,
    BacaDecoder,
    Command,
    DecoderCounters,
    MagnetCommand,
    Ping,
    Report,
    StatusReport,
    encode,
)
from payload_ctrl.config import Config

STEP_S = 0.005
"""Simulated loop period (s) between recorded inputs."""


@dataclass
class MavlinkPlayer:
    """Recorded MAVLink packets, handed out as they fall due; sent packets are kept."""

    packets: list[tuple[float, bytes]]
    now: float = -math.inf
    sent: list[tuple[float, bytes]] = field(default_factory=list)
    is_datagram: bool = True
    _next: int = 0

    def fileno(self) -> int | None:
        return None

    def recv(self) -> bytes:
        if self._next < len(self.packets) and self.packets[self._next][0] <= self.now:
            self._next += 1
            return self.packets[self._next - 1][1]
        return b""

    def send(self, packet: bytes) -> None:
        self.sent.append((self.now, packet))

    def close(self) -> None:
        """Nothing to close."""

    @property
    def next_time(self) -> float:
        return self.packets[self._next][0] if self._next < len(self.packets) else math.inf


@dataclass
class BoardPlayer:
    """Recorded board reports, handed out as they fall due; sent commands are kept."""

    reports: list[tuple[float, Report]]
    sent: list[tuple[float, Command]] = field(default_factory=list)
    on_bytes_in: Callable[[bytes], None] | None = None
    on_bytes_out: Callable[[bytes], None] | None = None
    counters: LinkCounters = field(default_factory=LinkCounters)
    drops: DecoderCounters = field(default_factory=DecoderCounters)
    _next: int = 0

    def fileno(self) -> int | None:
        return None

    def next_deadline(self, now: float) -> float:
        return self.next_time

    def wants_write(self) -> bool:
        return False

    def poll(self, now: float) -> list[Report]:
        due: list[Report] = []
        while self._next < len(self.reports) and self.reports[self._next][0] <= now:
            report = self.reports[self._next][1]
            due.append(report)
            self._next += 1
            if isinstance(report, StatusReport):
                self.counters.statuses += 1
            if self.on_bytes_in is not None:
                self.on_bytes_in(encode(report))
        return due

    def send(self, command: Command, now: float) -> bool:
        self.sent.append((now, command))
        if self.on_bytes_out is not None:
            self.on_bytes_out(encode(command))
        return True

    def close(self) -> None:
        """Nothing to close."""

    @property
    def next_time(self) -> float:
        return self.reports[self._next][0] if self._next < len(self.reports) else math.inf


@dataclass(frozen=True, slots=True)
class ReplayResult:
    """What the replay decided next to what was recorded."""

    inputs_mavlink: int
    inputs_board: int
    replayed_commands: list[tuple[float, Command]]
    recorded_commands: list[tuple[float, Command]]
    replayed_mavlink: int

    def goal_summary(self, commands: list[tuple[float, Command]]) -> list[tuple[int, ...]]:
        """Goal ticks of the arm commands and the actions of the magnet commands, in order."""
        out: list[tuple[int, ...]] = []
        for _, c in commands:
            if isinstance(c, ArmCommand):
                out.append(c.goal_ticks)
            elif isinstance(c, MagnetCommand):
                out.append((int(c.action),))
        return out


def load_recording(
    stem: Path, own_compid: int
) -> tuple[list[tuple[float, bytes]], list[tuple[float, Report]], list[tuple[float, Command]]]:
    """Inputs (MAVLink from others, board reports) and the recorded board commands of a log.

    The .board file holds the bytes as they crossed the UART, in chunks that need not align with
    frames: each direction is decoded as one stream, a frame taking the time of the chunk that
    completed it.
    """
    packets = []
    for time_us, packet in read_tlog(stem.with_suffix(".tlog")):
        compid = packet[6] if packet[0] == 0xFD else packet[4]
        if compid != own_compid:
            packets.append((time_us / 1e6, packet))
    reports: list[tuple[float, Report]] = []
    commands: list[tuple[float, Command]] = []
    from_board, to_board = BacaDecoder(REPORT_IDS), BacaDecoder(COMMAND_IDS)
    for rec in read_board_log(stem.with_suffix(".board")):
        t = rec.time_us / 1e6
        if rec.direction == FROM_BOARD:
            reports.extend((t, r) for r in from_board.feed(rec.data) if isinstance(r, Report))
        elif rec.direction == TO_BOARD:
            # a PING is the link's own (sent after each port open), not a decision of the core
            commands.extend(
                (t, c)
                for c in to_board.feed(rec.data)
                if isinstance(c, Command) and not isinstance(c, Ping)
            )
    return packets, reports, commands


def replay(stem: Path, config: Config) -> ReplayResult:
    """Run the recording at ``stem`` (.tlog and .board) through a fresh process."""
    packets, reports, recorded = load_recording(stem, config.mavlink.compid)
    mav = MavlinkPlayer(packets)
    board = BoardPlayer(reports)
    start = min(mav.next_time, board.next_time)
    if not math.isfinite(start):
        return ReplayResult(0, 0, [], recorded, 0)
    clock = [start]
    process = PayloadProcess(
        config,
        None,
        Endpoints("replay", "replay"),
        clock=lambda: clock[0],
        wall=lambda: clock[0],
        transport=mav,
        board=board,
    )
    now = start
    end = max(packets[-1][0] if packets else start, reports[-1][0] if reports else start)
    while now <= end + STEP_S:
        mav.now = now
        process.step(now)
        nxt = min(mav.next_time, board.next_time, now + STEP_S)
        now = max(nxt, now + 1e-6)
        clock[0] = now
    process.close()
    return ReplayResult(len(packets), len(reports), board.sent, recorded, len(mav.sent))


def encode_all(commands: list[tuple[float, Command]]) -> bytes:
    """The commands' frames back to back (for byte comparisons)."""
    return b"".join(encode(c) for _, c in commands)
