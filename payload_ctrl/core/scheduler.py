"""Board output scheduler: latest command wins, paced to what the UART can carry.

A command frame of ``B`` bytes takes ``B * 10 / baud`` seconds on an 8N1 wire. Arm commands that
arrive faster replace the pending one (never a queue of stale goals). A magnet command has a slot
of its own and goes first: no arm command can replace or delay it. (A pending GRAB or RELEASE in
an arm command is also carried into the arm command that replaces it.)
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from payload_ctrl.core.events import BoardCommandOut, MagnetAction, MagnetCommandOut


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

    __slots__ = ("_interval_s", "_magnet", "_next_free_s", "_pending", "_replaced", "_sent")

    def __init__(self, frame_bytes: int, baud: int) -> None:
        if frame_bytes <= 0 or baud <= 0:
            raise ValueError("frame_bytes and baud must be positive")
        self._interval_s = frame_bytes * 10.0 / baud
        self._next_free_s = float("-inf")
        self._pending: BoardCommandOut | None = None
        self._magnet: MagnetCommandOut | None = None
        self._sent = 0
        self._replaced = 0

    @property
    def interval_s(self) -> float:
        """Wire time (s) of one command frame."""
        return self._interval_s

    @property
    def pending(self) -> BoardCommandOut | None:
        """The arm command waiting for the wire, if any."""
        return self._pending

    @property
    def pending_magnet(self) -> MagnetCommandOut | None:
        """The magnet command waiting for the wire, if any."""
        return self._magnet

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

    def submit_magnet(self, command: MagnetCommandOut) -> None:
        """Queue a magnet command; it goes out before any arm command (a newer one replaces it)."""
        if self._magnet is not None:
            self._replaced += 1
        self._magnet = command

    def discard(self, seq: int) -> bool:
        """Forget the pending command numbered ``seq`` (arm or magnet); True when there was one."""
        if self._pending is not None and self._pending.seq == seq:
            self._pending = None
            return True
        if self._magnet is not None and self._magnet.seq == seq:
            self._magnet = None
            return True
        return False

    def drop_pending(self) -> bool:
        """Forget every pending command (e.g. the board is lost); True when one was dropped."""
        dropped = self._pending is not None or self._magnet is not None
        self._pending = self._magnet = None
        return dropped

    def poll(self, now: float) -> BoardCommandOut | MagnetCommandOut | None:
        """The command to write now, or None (nothing pending, or the wire is still busy)."""
        if now < self._next_free_s:
            return None
        command: BoardCommandOut | MagnetCommandOut | None
        if self._magnet is not None:
            command, self._magnet = self._magnet, None
        elif self._pending is not None:
            command, self._pending = self._pending, None
        else:
            return None
        self._next_free_s = now + self._interval_s
        self._sent += 1
        return command

    def next_due_s(self) -> float | None:
        """When ``poll`` will next release a command (s), or None when nothing is pending."""
        if self._pending is None and self._magnet is None:
            return None
        return self._next_free_s
