"""The half-duplex Dynamixel TTL bus: one wire, several servos, bytes in and bytes out.

A master (the board's servo UART, or a tool on ``--servo-bus``) writes instruction bytes through
a ``BusPort``; every servo that hears the bus's baud gets each packet, and whatever they answer
comes back on the same wire. Two servos answering at once collide: the line is idle-high, so a
0 bit wins and the master reads the AND of their bytes (a garbled packet, as on the real wire).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from mcu_emulator.ax12 import Ax12
from mcu_emulator.dynamixel import PacketDecoder

BITS_PER_BYTE = 10
"""8N1: start bit, 8 data bits, stop bit."""


@dataclass(slots=True)
class ServoBus:
    """The servos on one bus at ``baud_bps``; ``collisions`` counts packets two servos answered."""

    servos: Sequence[Ax12]
    baud_bps: float = 115200.0
    collisions: int = 0

    def port(self) -> BusPort:
        """A master's connection to the bus, with its own packet framing."""
        return BusPort(self)

    def step(self, now: float) -> None:
        """Advance every servo's motion to ``now`` (s)."""
        for s in self.servos:
            s.step(now)

    def deliver(self, packets_bytes: PacketDecoder, data: bytes, now: float) -> bytes:
        """Feed ``data`` through a master's framing to the servos; return the answers."""
        answers = bytearray()
        for packet in packets_bytes.feed(data):
            replies = [
                r for s in self.servos if s.hears(self.baud_bps) and (r := s.handle(packet, now))
            ]
            if len(replies) > 1:
                self.collisions += 1
                merged = bytearray(replies[0])
                for r in replies[1:]:
                    for k in range(min(len(merged), len(r))):
                        merged[k] &= r[k]
                    if len(r) > len(merged):
                        merged += r[len(merged) :]
                replies = [bytes(merged)]
            for r in replies:
                answers += r
        return bytes(answers)

    def wire_time_s(self, nbytes: int) -> float:
        """Seconds ``nbytes`` take on this bus."""
        return nbytes * BITS_PER_BYTE / self.baud_bps


@dataclass(slots=True)
class BusPort:
    """One master on the bus: ``transfer(bytes, now) -> answer bytes``."""

    bus: ServoBus
    decoder: PacketDecoder = field(default_factory=PacketDecoder)

    def transfer(self, data: bytes, now: float) -> bytes:
        """Write instruction bytes at ``now`` (s); return the status bytes the servos send back."""
        return self.bus.deliver(self.decoder, data, now)
