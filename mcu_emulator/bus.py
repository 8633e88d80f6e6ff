"""The half-duplex Dynamixel TTL bus: one wire, several servos, bytes in and bytes out, in time.

A master (the board's servo UART, or a tool on ``--servo-bus``) writes instruction bytes through
a ``BusPort`` at its own baud. Each byte takes its wire time (10 bits, 8N1); a servo hears a
packet only when the master's baud is within 3 % of its own Baud Rate register, when its last
byte has arrived; it answers after its Return Delay Time (the register's value x 2 us, ROBOTIS
e-Manual AX-12A) and its answer takes its wire time too. Two servos answering at once collide: the
line is idle-high, so a 0 bit wins and the master reads the AND of their bytes (a garbled packet,
as on the real wire). A master that gets no answer waits its timeout. ``BusPort.free_at`` is when
the master's last transaction ended: the board's firmware blocks in a transfer until then.

Two masters (the board and a tool on ``--servo-bus``) share the wire and neither listens before
it talks (Protocol 1.0 has no arbitration): bytes sent while another master's transaction, its
instruction or the answer to it, is on the line are ANDed with the bytes they overlap, both
ways, so both are garbled (``ServoBus.master_collisions``). A transaction is settled when it
starts: one that starts into it later garbles what of it is still to come on the wire (a tool's
answer not yet read, ``Answer.live``), but not what a master already took from it (the servos'
action, the board's copy of its answer).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from mcu_emulator.ax12 import Ax12
from mcu_emulator.dynamixel import PacketDecoder

BITS_PER_BYTE = 10
"""8N1: start bit, 8 data bits, stop bit."""


@dataclass(frozen=True, slots=True)
class Answer:
    """What a master hears back: the bytes, when the first begins and when the last ends (s);
    ``live`` the same bytes as the wire keeps them, garbled by a collision that comes later."""

    data: bytes
    start: float
    end: float
    live: bytearray = field(default_factory=bytearray)


LINE_MEMORY_S = 1.0
"""How long the bus keeps what was on the wire, for collisions with what comes later (s)."""


@dataclass(slots=True)
class Burst:
    """Bytes one master's transaction put on the wire (its instruction, or the answer to it):
    from ``start`` (s), ``byte_s`` each; ``data`` a view that a later collision garbles."""

    owner: object
    start: float
    byte_s: float
    data: memoryview

    @property
    def end(self) -> float:
        return self.start + len(self.data) * self.byte_s


@dataclass(slots=True)
class ServoBus:
    """The servos on one bus; ``baud_bps`` is the board's own servo UART baud; ``collisions``
    counts packets two servos answered."""

    servos: Sequence[Ax12]
    baud_bps: float = 115200.0
    collisions: int = 0
    master_collisions: int = 0
    """Transmissions that overlapped another master's transaction on the wire."""
    _line: list[Burst] = field(default_factory=list)

    def port(self, baud_bps: float | None = None) -> BusPort:
        """A master's connection to the bus at ``baud_bps`` (default: the board's), with its own
        packet framing."""
        return BusPort(self, self.baud_bps if baud_bps is None else baud_bps)

    def step(self, now: float) -> None:
        """Advance every servo's motion to ``now`` (s)."""
        for s in self.servos:
            s.step(now)

    def deliver(
        self,
        decoder: PacketDecoder,
        data: bytes,
        start: float,
        baud_bps: float,
        owner: object = None,
    ) -> Answer:
        """``data`` sent from ``start`` (s) at ``baud_bps`` by the master ``owner`` through its
        framing: the answers of the servos that hear that baud, both garbled where another
        master's transaction is on the wire at the same time."""
        byte_s = BITS_PER_BYTE / baud_bps
        self._line = [b for b in self._line if b.end > start - LINE_MEMORY_S]
        sent = bytearray(data)
        if self._collide(Burst(owner, start, byte_s, memoryview(sent))):
            self.master_collisions += 1
        arrived = start + len(sent) * byte_s
        self._line.append(Burst(owner, start, byte_s, memoryview(sent)))
        timed: list[tuple[float, bytes]] = []
        begin = end = arrived
        for packet in decoder.feed(sent):
            replies: list[tuple[float, bytes]] = []
            for s in self.servos:
                if s.hears(baud_bps) and (r := s.handle(packet, arrived)):
                    replies.append((s.return_delay_s(), r))
            if not replies:
                continue
            if len(replies) > 1:
                self.collisions += 1
                merged = bytearray(replies[0][1])
                for _, r in replies[1:]:
                    for k in range(min(len(merged), len(r))):
                        merged[k] &= r[k]
                    if len(r) > len(merged):
                        merged += r[len(merged) :]
                replies = [(min(d for d, _ in replies), bytes(merged))]
            delay, reply = replies[0]
            at = max(end, arrived + delay)
            if not timed:
                begin = at
            timed.append((at, reply))
            end = at + len(reply) * byte_s
        live = bytearray(b"".join(r for _, r in timed))
        view, offset = memoryview(live), 0
        for at, reply in timed:
            burst = Burst(owner, at, byte_s, view[offset : offset + len(reply)])
            if self._collide(burst):
                self.master_collisions += 1
            self._line.append(burst)
            offset += len(reply)
        return Answer(bytes(live), begin, end, live)

    def silence(self, owner: object, now: float) -> None:
        """The master ``owner`` is reset at ``now`` (s): what it would still have sent is not
        on the wire."""
        kept = []
        for b in self._line:
            if b.owner is owner and b.end > now:
                if b.start >= now:
                    continue
                b.data = b.data[: math.ceil((now - b.start) / b.byte_s)]
            kept.append(b)
        self._line = kept

    def _collide(self, new: Burst) -> bool:
        """AND ``new``'s bytes and another master's that overlap them on the wire, both ways;
        whether any did."""
        hit = False
        for old in self._line:
            if old.owner is new.owner or old.end <= new.start or new.end <= old.start:
                continue
            ours, theirs = bytes(new.data), bytes(old.data)
            for i, x in enumerate(ours):
                t0 = new.start + i * new.byte_s
                first = max(0, math.floor((t0 - old.start) / old.byte_s))
                last = min(len(theirs), math.ceil((t0 + new.byte_s - old.start) / old.byte_s))
                for j in range(first, last):
                    new.data[i] &= theirs[j]
                    old.data[j] &= x
                    hit = True
        return hit

    def answer_rate_bps(self, master_bps: float) -> float:
        """The bit rate the servos that hear ``master_bps`` answer at: their own (the Baud Rate
        register's), whatever the master's error."""
        for s in self.servos:
            if s.hears(master_bps):
                return s.bit_rate_bps()
        return master_bps


def wire_time_s(nbytes: int, baud_bps: float) -> float:
    """Seconds ``nbytes`` take on a wire at ``baud_bps``."""
    return nbytes * BITS_PER_BYTE / baud_bps


@dataclass(slots=True)
class BusPort:
    """One master on the bus, at ``baud_bps``."""

    bus: ServoBus
    baud_bps: float = 115200.0
    decoder: PacketDecoder = field(default_factory=PacketDecoder)
    free_at: float = float("-inf")
    """When the last transaction ended (s)."""
    busy_s: float = 0.0
    """Bus time this master's transactions took, timeouts included (s)."""

    def exchange(self, data: bytes, now: float, expect: int = 0, timeout_s: float = 0.0) -> Answer:
        """Send instruction bytes from ``now`` (s; or when the last transaction ends) and listen
        for ``expect`` bytes; with fewer, the master waits ``timeout_s`` after its last byte."""
        start = max(now, self.free_at)
        answer = self.bus.deliver(self.decoder, data, start, self.baud_bps, self)
        end = answer.end
        if expect and len(answer.data) < expect:
            end = max(end, start + wire_time_s(len(data), self.baud_bps) + timeout_s)
        self.busy_s += end - start
        self.free_at = end
        return answer

    def transfer(self, data: bytes, now: float, expect: int = 0, timeout_s: float = 0.0) -> bytes:
        """``exchange``'s bytes."""
        return self.exchange(data, now, expect, timeout_s).data
