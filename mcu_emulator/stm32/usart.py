"""The USARTs (RM0091 27): USART1 on the servo line (half duplex, one wire) and USART2 to the
companion (its bytes moved by DMA)."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from mcu_emulator.bus import BusPort

RX_TOLERANCE = 0.0333
"""The USART receiver's tolerance to a clock mismatch, 16x oversampling, ONEBIT = 0, BRR[3:0]
not 0 (RM0091 27.5.5, table 87: 3.33 %; 3.75 % when BRR[3:0] = 0)."""

Check = Callable[[bool, str], None]
"""Records a register access against RM0091 when its condition is false."""


@dataclass
class Uart:
    """USART1 or USART2 (RM0091 27.8): BRR, CR1 (UE, RE, TE), CR3 (HDSEL, DMAR, DMAT, OVRDIS),
    ISR (TXE, TC, RXNE), RDR, TDR; the transmitter is TDR then the shift register (27.5.2).
    ``tx`` holds (start time, byte) as the bytes go out; ``rx`` the bytes arriving, by time."""

    name: str
    base: int
    cr1: int = 0
    cr2: int = 0
    cr3: int = 0
    brr: int = 0
    rdr: int = 0
    rxne: bool = False
    shift_free_at: float = -math.inf
    """When the shift register can take the next byte."""
    tdr_loaded_at: float = -math.inf
    """When the byte last written into TDR moves on into the shift register."""
    tx: list[tuple[float, int]] = field(default_factory=list)
    rx: deque[tuple[float, int]] = field(default_factory=deque)
    re_since: float = math.inf
    """Since when the receiver is on (a byte whose start bit came earlier is lost)."""
    lost: int = 0
    """Bytes lost: overwritten before they were read, or a clock mismatch past the tolerance."""

    def bit_rate(self, fck: float) -> float:
        """Bits a second, 16x oversampling (RM0091 27.5.4: baud = fCK / USARTDIV)."""
        return fck / self.brr if self.brr else 0.0

    def byte_s(self, fck: float) -> float:
        rate = self.bit_rate(fck)
        return 10.0 / rate if rate else math.inf

    def send(self, byte: int, t: float, fck: float) -> None:
        """A byte into TDR at ``t``: it starts when the shift register is free."""
        start = max(t, self.shift_free_at)
        self.shift_free_at = start + self.byte_s(fck)
        self.tdr_loaded_at = start
        self.tx.append((start, byte))

    def txe(self, t: float) -> bool:
        return t >= self.tdr_loaded_at

    def tc(self, t: float) -> bool:
        return t >= self.shift_free_at

    def receive(self, t: float) -> None:
        """Bytes whose stop bit has come by ``t`` into RDR (the last one wins: OVRDIS)."""
        while self.rx and self.rx[0][0] <= t:
            _, byte = self.rx.popleft()
            if self.rxne:
                self.lost += 1
            self.rdr, self.rxne = byte, True

    def next_change(self, t: float) -> float:
        """When a flag the firmware may be polling next changes, after ``t`` (inf when none
        will). A byte that arrived by ``t`` is no change to come: one the DMA takes stays in
        ``rx`` until the CPU's slice ends, and waiting for it would stop the time."""
        times = [x for x in (self.tdr_loaded_at, self.shift_free_at) if x > t]
        times += [next((at for at, _ in self.rx if at > t), math.inf)]
        return min(times)

    def peek(self, off: int, t: float) -> int:
        """A register's value at ``t``; reading RDR clears RXNE (27.8.10)."""
        if not self.cr3 & 0x40:  # no DMA reads it
            self.receive(t)
        if off == 0x1C:  # ISR
            return (
                (0x80 if self.txe(t) else 0)
                | (0x40 if self.tc(t) else 0)
                | (0x20 if self.rxne else 0)
            )
        if off == 0x24:  # RDR
            self.rxne = False
            return self.rdr
        return {0x00: self.cr1, 0x04: self.cr2, 0x08: self.cr3, 0x0C: self.brr}.get(off, 0)

    def write(self, off: int, value: int, t: float, fck: float, check: Check) -> None:
        if off == 0x00:
            self._set_cr1(value, t, fck)
        elif off == 0x04:
            check(not self.cr1 & 1, f"{self.name} CR2 written with UE set (27.8.2)")
            self.cr2 = value
        elif off == 0x08:
            check(
                not self.cr1 & 1 or (value ^ self.cr3) & 0x8 == 0,
                f"{self.name} HDSEL changed with UE set (27.8.3)",
            )
            self.cr3 = value
        elif off == 0x0C:
            check(not self.cr1 & 1, f"{self.name} BRR written with UE set (27.8.4)")
            check(value >= 16, f"{self.name} BRR {value} below 16 (27.5.4)")
            self.brr = value & 0xFFFF
        elif off == 0x20:  # ICR
            pass
        elif off == 0x28:  # TDR
            check(self.cr1 & 0x9 == 0x9, f"{self.name} TDR written with UE or TE off")
            self._transmit(value & 0xFF, t, fck, check)

    def _receiver_switch(self, value: int, t: float) -> None:
        """CR1's RE: switched on, the receiver hears only bytes that start from now."""
        if value & 0x4 and not self.cr1 & 0x4:
            self.re_since = t
            self.receive(t)
            self.rxne = False
        if not value & 0x4:
            self.re_since = math.inf

    def _set_cr1(self, value: int, t: float, fck: float) -> None:
        self._receiver_switch(value, t)
        self.cr1 = value

    def _transmit(self, byte: int, t: float, fck: float, check: Check) -> None:
        self.send(byte, t, fck)


@dataclass
class ServoUart(Uart):
    """USART1 on the servo line: its bytes go to the servos (``port``) as one burst once they
    have left the pin, and the servos' answers come back to its receiver."""

    port: BusPort | None = None
    burst: list[tuple[float, int]] = field(default_factory=list)
    """The bytes of the burst under way: (start time, byte)."""
    log: deque[tuple[float, bytes]] = field(default_factory=lambda: deque(maxlen=4096))
    """The bursts sent on the servo line: (first byte's start, bytes)."""

    def _set_cr1(self, value: int, t: float, fck: float) -> None:
        self._receiver_switch(value, t)
        self.flush(t, fck)
        self.cr1 = value

    def _transmit(self, byte: int, t: float, fck: float, check: Check) -> None:
        if self.burst and t > self.shift_free_at:
            self.flush(t, fck)
        check(bool(self.cr3 & 0x8), "USART1 sends without HDSEL: the servo line is one wire")
        self.send(byte, t, fck)
        start, sent = self.tx[-1]
        self.burst.append((start, sent))
        if self.cr1 & 0x4:  # the receiver on: a half-duplex line echoes our own bytes
            self.rx.append((start + self.byte_s(fck), sent))
        self.tx.clear()

    def flush(self, t: float, fck: float) -> None:
        """The bytes sent on the servo line as one burst to the servos, once they have left the
        pin; their answers come back at the servos' own bit rate, heard by the receiver while it
        is on and within its tolerance of our rate."""
        if not self.burst or t < self.shift_free_at:
            return
        assert self.port is not None, "USART1 sends with no servo bus"
        ours = self.bit_rate(fck)
        start = self.burst[0][0]
        data = bytes(b for _, b in self.burst)
        self.burst.clear()
        self.log.append((start, data))
        port = self.port
        answer = port.bus.deliver(port.decoder, data, start, ours, port)
        port.busy_s += max(answer.end, self.shift_free_at) - start
        port.free_at = max(port.free_at, answer.end, self.shift_free_at)
        if not answer.data:
            return
        theirs = port.bus.answer_rate_bps(ours)
        byte_s = 10.0 / theirs
        for k, byte in enumerate(answer.data):
            arrives = answer.start + (k + 1) * byte_s
            if abs(theirs / ours - 1.0) > RX_TOLERANCE:
                self.lost += 1  # framing errors: nothing the receiver can read
                continue
            self.rx.append((arrives, byte))


@dataclass
class CompanionUart(Uart):
    """USART2 to the companion, whose end of the line runs at ``companion_baud`` (bit/s)."""

    companion_baud: float = 115200.0

    def from_companion(self, t: float, byte: int, fck: float) -> None:
        """A byte from the companion whose stop bit arrives at ``t``."""
        if self.cr1 & 0x5 != 0x5 or t - 10.0 / self.companion_baud < self.re_since:
            self.lost += 1
            return
        if abs(self.bit_rate(fck) / self.companion_baud - 1.0) > RX_TOLERANCE:
            self.lost += 1
            return
        self.rx.append((t, byte))

    def to_companion(self, t: float, fck: float) -> list[tuple[float, int]]:
        """The bytes started on the TX pin by ``t``, with their start times, as the companion
        reads them (none past the tolerance of its rate: framing errors)."""
        out = [(s, b) for s, b in self.tx if s <= t]
        del self.tx[: len(out)]
        rate = self.bit_rate(fck)
        if out and abs(rate / self.companion_baud - 1.0) > RX_TOLERANCE:
            self.lost += len(out)  # the companion's receiver reads framing errors
            return []
        return out
