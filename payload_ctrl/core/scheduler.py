"""Board output scheduler: latest command wins, paced to what the UART can carry.

A command frame of ``B`` bytes takes ``B * 10 / baud`` seconds on an 8N1 wire. Commands that
arrive faster replace the pending one (never a queue of stale goals), except that a magnet action
is never lost: a pending GRAB or RELEASE is carried into the command that replaces it, unless the
newer command names a magnet action of its own.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from payload_ctrl.core.events import BoardCommandOut, MagnetAction


@dataclass(frozen=True, slots=True)
class SchedulerCounters:
    """Commands sent, and pending ones replaced by a newer one before they could go out."""

    sent: int
    replaced: int


class BoardScheduler:
    """Holds at most one pending command and releases it when the wire is free.

    Parameters
    ----------
    frame_bytes:
        Bytes of one command frame on the wire.
    baud:
        UART baud rate (bit/s), 8N1: 10 bits a byte.
    """

    __slots__ = ("_interval_s", "_next_free_s", "_pending", "_replaced", "_sent")

    def __init__(self, frame_bytes: int, baud: int) -> None:
        if frame_bytes <= 0 or baud <= 0:
            raise ValueError("frame_bytes and baud must be positive")
        self._interval_s = frame_bytes * 10.0 / baud
        self._next_free_s = float("-inf")
        self._pending: BoardCommandOut | None = None
        self._sent = 0
        self._replaced = 0

    @property
    def interval_s(self) -> float:
        """Wire time (s) of one command frame."""
        return self._interval_s

    @property
    def pending(self) -> BoardCommandOut | None:
        """The command waiting for the wire, if any."""
        return self._pending

    def counters(self) -> SchedulerCounters:
        """A snapshot of the counters."""
        return SchedulerCounters(self._sent, self._replaced)

    def submit(self, command: BoardCommandOut) -> None:
        """Queue ``command`` in place of any pending one (keeping a pending magnet action)."""
        old = self._pending
        if old is not None:
            self._replaced += 1
            if command.magnet is MagnetAction.KEEP and old.magnet is not MagnetAction.KEEP:
                command = replace(command, magnet=old.magnet)
        self._pending = command

    def drop_pending(self) -> BoardCommandOut | None:
        """Forget the pending command (e.g. the board is lost); returns it."""
        old, self._pending = self._pending, None
        return old

    def poll(self, now: float) -> BoardCommandOut | None:
        """The command to write now, or None (nothing pending, or the wire is still busy)."""
        command = self._pending
        if command is None or now < self._next_free_s:
            return None
        self._pending = None
        self._next_free_s = now + self._interval_s
        self._sent += 1
        return command

    def next_due_s(self) -> float | None:
        """When ``poll`` will next release a command (s), or None when nothing is pending."""
        return None if self._pending is None else self._next_free_s
