"""What the process's loop talks through: its clock, the two links' ports, its endpoints."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from payload_ctrl.app.recording import to_us
from payload_ctrl.board.framing import DecoderCounters
from payload_ctrl.board.link import LinkCounters
from payload_ctrl.board.protocol import Command
from payload_ctrl.board.reports import Report


class AnchoredClock:
    """Monotonic time on the Unix time scale, in whole microseconds (s): the wall clock's reading
    at the start plus the monotonic clock's advance since, each reading later than the last.

    The loop's ``now`` is then, to a few microseconds, the recording's time stamp and the Unix
    time of the start plus the time since (docs/replay.md); a wall clock stepped later moves
    neither.
    """

    def __init__(
        self,
        wall: Callable[[], float] = time.time,
        monotonic_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self._monotonic_ns = monotonic_ns
        self._base_us = to_us(wall()) - monotonic_ns() // 1000
        self._last_us = 0

    def __call__(self) -> float:
        us = max(self._base_us + self._monotonic_ns() // 1000, self._last_us + 1)
        self._last_us = us
        return us / 1e6


class MavlinkPort(Protocol):
    """What the loop needs of a MAVLink transport (``MavlinkTransport``, or a log player)."""

    is_datagram: bool

    def fileno(self) -> int | None: ...
    def recv(self) -> bytes: ...
    def send(self, packet: bytes) -> None: ...
    def close(self) -> None: ...


class BoardPort(Protocol):
    """What the loop needs of the board link (``BoardLink``, or a log player)."""

    on_bytes_in: Callable[[bytes], None] | None
    """Called with every chunk read from the UART, as read (the recording hooks in here)."""
    on_bytes_out: Callable[[bytes], None] | None
    """Called with every chunk the UART took, as written (the recording hooks in here)."""

    @property
    def counters(self) -> LinkCounters: ...
    @property
    def drops(self) -> DecoderCounters: ...
    def fileno(self) -> int | None: ...
    def next_deadline(self, now: float) -> float: ...
    def wants_write(self) -> bool: ...
    def poll(self, now: float) -> list[Report]: ...
    def send(self, command: Command, now: float) -> bool: ...
    def close(self) -> None: ...


@dataclass(frozen=True, slots=True)
class Endpoints:
    """Where the process talks: MAVLink connection string, board serial URL, recording stem."""

    mavlink_url: str
    board_url: str
    log_stem: Path | None = None
