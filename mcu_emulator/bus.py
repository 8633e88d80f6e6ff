"""The half-duplex Dynamixel TTL bus: one wire, several servos, bytes in and bytes out, in time.

A master (the board's servo UART, or a tool on ``--servo-bus``) writes instruction bytes through
a ``BusPort`` at its own baud. Each byte takes its wire time (10 bits, 8N1); a servo hears a
packet only when the master's baud is within 3 % of its own Baud Rate register, when its last
byte has arrived; it answers after its Return Delay Time (the register's value x 2 us, ROBOTIS
e-Manual AX-12A) and its answer takes its wire time too. Two servos answering at once collide: the
line is idle-high, so a 0 bit wins and the master reads the AND of their bytes (a garbled packet,
as on the real wire). A master that gets no answer waits its timeout. ``BusPort.free_at`` is when
the master's last transaction ended: the board's firmware blocks in a transfer until then.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from mcu_emulator.ax12 import Ax12
from mcu_emulator.dynamixel import PacketDecoder

BITS_PER_BYTE = 10
"""8N1: start bit, 8 data bits, stop bit."""


@dataclass(frozen=True, slots=True)
class Answer:
    """What a master hears back: the bytes, when the first begins and when the last ends (s)."""

    data: bytes
    start: float
    end: float


@dataclass(slots=True)
class ServoBus:
    """The servos on one bus; ``baud_bps`` is the board's own servo UART baud; ``collisions``
    counts packets two servos answered."""

    servos: Sequence[Ax12]
    baud_bps: float = 115200.0
    collisions: int = 0

    def port(self, baud_bps: float | None = None) -> BusPort:
        """A master's connection to the bus at ``baud_bps`` (default: the board's), with its own
        packet framing."""
        return BusPort(self, self.baud_bps if baud_bps is None else baud_bps)

    def step(self, now: float) -> None:
        """Advance every servo's motion to ``now`` (s)."""
        for s in self.servos:
            s.step(now)

    def deliver(self, decoder: PacketDecoder, data: bytes, start: float, baud_bps: float) -> Answer:
        """``data`` sent from ``start`` (s) at ``baud_bps`` through a master's framing: the
        answers of the servos that hear that baud."""
        arrived = start + wire_time_s(len(data), baud_bps)
        answers = bytearray()
        begin = end = arrived
        for packet in decoder.feed(data):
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
            if not answers:
                begin = max(end, arrived + delay)
            end = max(end, arrived + delay) + wire_time_s(len(reply), baud_bps)
            answers += reply
        return Answer(bytes(answers), begin, end)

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
        answer = self.bus.deliver(self.decoder, data, start, self.baud_bps)
        end = answer.end
        if expect and len(answer.data) < expect:
            end = max(end, start + wire_time_s(len(data), self.baud_bps) + timeout_s)
        self.busy_s += end - start
        self.free_at = end
        return answer

    def transfer(self, data: bytes, now: float, expect: int = 0, timeout_s: float = 0.0) -> bytes:
        """``exchange``'s bytes."""
        return self.exchange(data, now, expect, timeout_s).data
