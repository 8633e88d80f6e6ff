"""DMA1 (RM0091 10): channel 4 moves the companion UART's transmit bytes from memory into
USART2_TDR, channel 5 its received bytes from USART2_RDR into a circular buffer in RAM."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from mcu_emulator.stm32.memory_map import USART2

if TYPE_CHECKING:
    from mcu_emulator.stm32.chip import Stm32

TX_CHANNEL = 4
RX_CHANNEL = 5


@dataclass
class DmaChannel:
    """One DMA channel (RM0091 10.4.3-10.4.6): CCR (EN, DIR, CIRC, MINC), CNDTR, CPAR, CMAR."""

    ccr: int = 0
    cndtr: int = 0
    cpar: int = 0
    cmar: int = 0
    reload: int = 0
    """CNDTR as written: circular mode reloads it (10.3.6)."""
    loads: deque[float] = field(default_factory=deque)
    """Memory-to-peripheral: when each byte still counted in CNDTR moves into TDR."""

    @property
    def enabled(self) -> bool:
        return bool(self.ccr & 1)


def _register(off: int) -> tuple[int | None, int]:
    """Channel (1..5) and register offset (0 CCR, 4 CNDTR, 8 CPAR, C CMAR) of a DMA address."""
    if off < 0x08:
        return None, off
    ch, reg = divmod(off - 0x08, 20)
    if ch >= 5 or reg > 0xC:
        return None, reg
    return ch + 1, reg


class Dma:
    """The five channels of DMA1 by number."""

    def __init__(self, chip: Stm32) -> None:
        self.chip = chip
        self.channels = {ch: DmaChannel() for ch in range(1, 6)}

    def __getitem__(self, channel: int) -> DmaChannel:
        return self.channels[channel]

    def peek(self, off: int) -> int:
        ch, reg = _register(off)
        if ch is None:
            return 0
        c = self.channels[ch]
        if reg == 0x4:
            t = self.chip.t
            self.tx_moved(t)
            self.deliver_rx(t)
        return {0x0: c.ccr, 0x4: c.cndtr, 0x8: c.cpar, 0xC: c.cmar}[reg]

    def write(self, off: int, value: int) -> None:
        ch, reg = _register(off)
        if ch is None:
            return
        check = self.chip.check
        c = self.channels[ch]
        if reg == 0x0:
            if value & 1 and not c.enabled:
                c.reload = c.cndtr
                if value & 0x10:  # memory to peripheral: USART2 TX
                    check(
                        c.cpar == USART2 + 0x28, f"DMA channel {ch} to {c.cpar:#x}, not USART2_TDR"
                    )
                    self._start_tx(c)
                else:
                    check(
                        c.cpar == USART2 + 0x24,
                        f"DMA channel {ch} from {c.cpar:#x}, not USART2_RDR",
                    )
            if not value & 1:
                self.tx_moved(self.chip.t)
                c.loads.clear()
            c.ccr = value
        else:
            check(not c.enabled, f"DMA channel {ch} register written while enabled (10.4.4)")
            if reg == 0x4:
                c.cndtr = value & 0xFFFF
            elif reg == 0x8:
                c.cpar = value
            else:
                c.cmar = value

    def _start_tx(self, c: DmaChannel) -> None:
        """Memory to TDR as the transmitter frees it (27.5.15): the bytes are read now."""
        chip = self.chip
        u = chip.usart[USART2]
        ok = u.cr1 & 0x9 == 0x9 and u.cr3 & 0x80  # UE, TE, DMAT
        chip.check(bool(ok), "TX DMA enabled with USART2's transmitter or DMAT off")
        data = chip.read_ram(c.cmar, c.cndtr) if c.cndtr else b""
        f, t = chip.sysclk, chip.t
        for byte in data:
            load = max(t, u.shift_free_at - u.byte_s(f)) if u.shift_free_at > t else t
            c.loads.append(load)
            u.send(byte, load, f)

    def tx_moved(self, t: float) -> None:
        """Channel 4's count brought down by the bytes moved into TDR by ``t``."""
        c = self.channels[TX_CHANNEL]
        while c.loads and c.loads[0] <= t:
            c.loads.popleft()
            c.cndtr -= 1

    def deliver_rx(self, t: float) -> None:
        """The bytes USART2 received by ``t`` into memory."""
        u2 = self.chip.usart[USART2]
        while u2.rx and u2.rx[0][0] <= t:
            _, byte = u2.rx.popleft()
            self._rx(byte)

    def _rx(self, byte: int) -> None:
        """A byte USART2 received into memory by channel 5 (circular, 10.3.6)."""
        c = self.channels[RX_CHANNEL]
        u2 = self.chip.usart[USART2]
        if not (c.enabled and u2.cr3 & 0x40 and c.reload):
            u2.lost += 1
            return
        at = c.cmar + (c.reload - c.cndtr)
        self.chip.write_ram(at, bytes((byte,)))
        c.cndtr -= 1
        if c.cndtr == 0 and c.ccr & 0x20:
            c.cndtr = c.reload

    def next_tx_move(self) -> float | None:
        """When channel 4 moves its last byte still counted (None when none is)."""
        loads = self.channels[TX_CHANNEL].loads
        return loads[-1] if loads else None
