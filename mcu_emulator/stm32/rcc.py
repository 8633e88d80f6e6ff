"""The reset and clock control (RM0091 6): the oscillators (HSI 8 MHz, HSI48, the PLL), the
system clock switch, the peripherals' clock enables and the reset flags."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from mcu_emulator.stm32.memory_map import DMA1, GPIOA, TIM2, TIM3, USART1, USART2

if TYPE_CHECKING:
    from mcu_emulator.stm32.chip import Stm32

HSI_HZ = 8_000_000.0
"""The internal RC oscillator the chip resets on (RM0091 6.2.2)."""
HSI48_HZ = 48_000_000.0
"""The internal 48 MHz oscillator (RM0091 6.2.3)."""
HSI48_START_S = 5e-6
PLL_LOCK_S = 200e-6

_CLOCK_ENABLE = {
    TIM2: (0x1C, 0),
    TIM3: (0x1C, 1),
    USART2: (0x1C, 17),
    USART1: (0x18, 14),
    DMA1: (0x14, 0),
    GPIOA: (0x14, 17),
}
"""Each peripheral's clock enable: (register offset, bit) (RM0091 6.4.6-6.4.8)."""


class Rcc:
    """The RCC's registers by offset (CR, CFGR, AHBENR, APB2ENR, APB1ENR, CSR, CR2) and when
    the PLL and the HSI48 become ready (s)."""

    def __init__(
        self,
        chip: Stm32,
        *,
        clock_error: float,
        hsi48_starts: bool,
        pll_locks: bool,
        power_on: bool,
    ) -> None:
        self.chip = chip
        self.clock_error = clock_error
        self.hsi48_starts = hsi48_starts
        self.pll_locks = pll_locks
        # RCC (RM0091 6.4): reset values
        self.regs = {
            0x00: 0x0000_0083,  # CR: HSION, HSIRDY
            0x04: 0,  # CFGR
            0x14: 0x0000_0014,  # AHBENR: SRAM, FLITF
            0x18: 0,  # APB2ENR
            0x1C: 0,  # APB1ENR
            0x24: 0x0C00_0000 if power_on else 0x0400_0000,  # CSR: PORRSTF | PINRSTF, or PINRSTF
            0x34: 0,  # CR2
        }
        self.hsi48_ready_at = math.inf
        self.pll_ready_at = math.inf

    @property
    def sysclk(self) -> float:
        """SYSCLK (Hz) as the RCC selects it (RM0091 6.2.6), with the oscillators' error."""
        sws = (self.regs[0x04] >> 2) & 3
        err = 1.0 + self.clock_error
        if sws == 3:
            return HSI48_HZ * err
        if sws == 2:
            mul = ((self.regs[0x04] >> 18) & 0xF) + 2
            return HSI_HZ / 2 * min(mul, 16) * err
        return HSI_HZ * err

    def clocked(self, base: int) -> bool:
        """RM0091 6.4.6-6.4.8: a peripheral's registers need its clock enabled."""
        bit = _CLOCK_ENABLE.get(base)
        return bit is None or bool(self.regs[bit[0]] >> bit[1] & 1)

    def peek(self, off: int) -> int:
        t = self.chip.t
        if off == 0x00:
            cr = self.regs[0x00] & ~(1 << 25)
            return cr | (1 << 25 if t >= self.pll_ready_at else 0)
        if off == 0x34:
            cr2 = self.regs[0x34] & ~(1 << 17)
            return cr2 | (1 << 17 if t >= self.hsi48_ready_at else 0)
        return self.regs.get(off, 0)

    def write(self, off: int, value: int) -> None:
        chip = self.chip
        t = chip.t
        if off == 0x00:
            if value & (1 << 24) and not self.regs[0x00] & (1 << 24):
                self.pll_ready_at = t + PLL_LOCK_S if self.pll_locks else math.inf
            if not value & (1 << 24):
                self.pll_ready_at = math.inf
            self.regs[0x00] = (value & ~(1 << 25)) | 0x3  # HSI stays on and ready
        elif off == 0x34:
            if value & (1 << 16) and not self.regs[0x34] & (1 << 16):
                self.hsi48_ready_at = t + HSI48_START_S if self.hsi48_starts else math.inf
            if not value & (1 << 16):
                self.hsi48_ready_at = math.inf
            self.regs[0x34] = value & ~(1 << 17)
        elif off == 0x04:
            sw = value & 3
            ready = {0: True, 2: t >= self.pll_ready_at, 3: t >= self.hsi48_ready_at}.get(sw, False)
            # 6.4.2: SWS follows SW once the selected oscillator is ready; else it stays
            sws = sw if ready else (self.regs[0x04] >> 2) & 3
            if ready and sw == 2:
                chip.check(((value >> 15) & 3) in (0, 1), "PLL source not from the HSI")
            self.regs[0x04] = (value & ~0xC) | (sws << 2)
            chip.check(
                self.sysclk <= 24e6 * 1.05 or chip.flash_if.acr & 7 >= 1,
                f"SYSCLK {self.sysclk / 1e6:.0f} MHz with no flash wait state (RM0091 3.5.1)",
            )
            for u in chip.usart.values():  # a baud computed for another clock
                u.shift_free_at = min(u.shift_free_at, t)
        elif off == 0x24:
            if value & (1 << 24):  # RMVF clears the reset flags
                value &= 0x00FF_FFFF
            self.regs[0x24] = value & ~(1 << 24)
        else:
            self.regs[off] = value
