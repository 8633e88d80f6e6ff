"""Bytes paced to a baud rate: a pseudo-terminal has none, so the emulator keeps the wire's time.

Each byte takes ``10 / baud`` seconds (8N1) after the one before it; a byte is released when its
stop bit would have arrived, plus ``latency_s`` (the delay fault). Sans-I/O: push at a time, pop
what is due at a later time.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

BITS_PER_BYTE = 10


@dataclass(slots=True)
class Pacer:
    """A UART shift register with a queue in front of it."""

    baud_bps: float = 115200.0
    latency_s: float = 0.0
    _chunks: deque[tuple[float, bytes | bytearray]] = field(default_factory=deque)
    _head_sent: int = 0
    _free_at: float = float("-inf")
    _queued: int = 0

    def __post_init__(self) -> None:
        if not self.baud_bps > 0:
            raise ValueError(f"baud {self.baud_bps}: need > 0")

    @property
    def byte_s(self) -> float:
        """Seconds one byte takes on the wire."""
        return BITS_PER_BYTE / self.baud_bps

    @property
    def queued(self) -> int:
        """Bytes pushed and not yet released."""
        return self._queued

    def push(self, data: bytes | bytearray, now: float) -> None:
        """Queue ``data`` for sending from ``now`` (s) on, after what is already queued (a
        bytearray is read as it is when each byte goes out: a wire that garbles it later)."""
        if not data:
            return
        start = max(self._free_at, now)
        self._chunks.append((start, data))
        self._free_at = start + len(data) * self.byte_s
        self._queued += len(data)

    def pop_due(self, now: float) -> bytes:
        """The bytes whose last bit has gone out by ``now`` (s), plus the latency."""
        out = bytearray()
        bt = self.byte_s
        t = now - self.latency_s
        while self._chunks:
            start, data = self._chunks[0]
            done = min(len(data), int((t - start) / bt + 1e-9))
            if done <= self._head_sent:
                break
            out += data[self._head_sent : done]
            if done < len(data):
                self._head_sent = done
                break
            self._chunks.popleft()
            self._head_sent = 0
        self._queued -= len(out)
        return bytes(out)

    def pop_due_timed(self, now: float) -> list[tuple[float, int]]:
        """``pop_due``'s bytes, each with the time its stop bit arrived (s)."""
        first = self._head_sent
        chunks = [(start, len(data)) for start, data in self._chunks]
        out = self.pop_due(now)
        times: list[float] = []
        for start, size in chunks:
            while first < size and len(times) < len(out):
                times.append(start + (first + 1) * self.byte_s + self.latency_s)
                first += 1
            first = 0
        return list(zip(times, out, strict=True))

    def next_due(self) -> float:
        """When the next byte is due (s), or infinity when nothing is queued."""
        if not self._chunks:
            return float("inf")
        start, _ = self._chunks[0]
        return start + (self._head_sent + 1) * self.byte_s + self.latency_s

    def clear(self) -> int:
        """Drop everything queued (a reset); returns how many bytes were dropped."""
        n = self._queued
        self._chunks.clear()
        self._head_sent = 0
        self._queued = 0
        self._free_at = float("-inf")
        return n
