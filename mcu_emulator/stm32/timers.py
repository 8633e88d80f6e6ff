"""TIM2 (the firmware's microsecond clock) and TIM3 (the magnet's PWM on PA6), RM0091 18."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from mcu_emulator.stm32.memory_map import TIM2, TIM3

if TYPE_CHECKING:
    from mcu_emulator.stm32.chip import Stm32


@dataclass
class Timer:
    """TIM2 / TIM3 (RM0091 18.4): the counter runs at fCK / (PSC + 1) from CEN, wrapping at ARR;
    PSC and, with ARPE, ARR and a preloaded CCR1 (OC1PE) take effect at an update event (18.3.1),
    UG forces one and restarts the count."""

    cr1: int = 0
    ccmr1: int = 0
    ccer: int = 0
    psc: int = 0
    arr: int = 0xFFFF
    ccr1: int = 0
    psc_active: int = 0
    arr_active: int = 0xFFFF
    ccr1_active: int = 0
    epoch: float = 0.0
    """When the count was last 0."""
    running: bool = False

    def freq(self, fck: float) -> float:
        return fck / (self.psc_active + 1)

    def count(self, t: float, fck: float) -> int:
        if not self.running:
            return 0
        ticks = math.floor((t - self.epoch) * self.freq(fck) + 1e-9)
        return ticks % (self.arr_active + 1)

    def period_s(self, fck: float) -> float:
        return (self.arr_active + 1) / self.freq(fck)

    def peek(self, off: int, t: float, fck: float) -> int:
        return {
            0x00: self.cr1,
            0x18: self.ccmr1,
            0x20: self.ccer,
            0x24: self.count(t, fck),
            0x28: self.psc,
            0x2C: self.arr,
            0x34: self.ccr1,
        }.get(off, 0)


class Timers:
    """TIM2 and TIM3 by base address, and the pulse TIM3_CH1 puts on PA6 for the magnet:
    ``set_pwm_us`` is told each change of its width (us, 0 = none) with its time (s)."""

    def __init__(self, chip: Stm32, set_pwm_us: Callable[[float, float], None]) -> None:
        self.chip = chip
        self.set_pwm_us = set_pwm_us
        self.units = {TIM2: Timer(), TIM3: Timer()}
        self.pwm_pending: deque[tuple[float, float]] = deque()
        """CCR1 values written with preload on, and the update event they take effect at."""
        self.pwm_us = 0.0

    def __getitem__(self, base: int) -> Timer:
        return self.units[base]

    def write(self, base: int, off: int, value: int) -> None:
        tim, t, f = self.units[base], self.chip.t, self.chip.sysclk
        if off == 0x00:
            if value & 1 and not tim.running:
                tim.running, tim.epoch = True, t
            tim.running = bool(value & 1)
            tim.cr1 = value
        elif off == 0x14 and value & 1:  # EGR UG: an update event, the count restarts
            tim.psc_active, tim.arr_active, tim.ccr1_active = tim.psc, tim.arr, tim.ccr1
            tim.epoch = t
            if base == TIM3:
                self._pwm_at(t)
        elif off == 0x18:
            tim.ccmr1 = value
        elif off == 0x20:
            tim.ccer = value
        elif off == 0x24:
            tim.epoch = t - value / tim.freq(f)
        elif off == 0x28:
            tim.psc = value & 0xFFFF
        elif off == 0x2C:
            tim.arr = value
            if not tim.cr1 & 0x80:
                tim.arr_active = value
        elif off == 0x34:
            tim.ccr1 = value & 0xFFFF
            if base == TIM3:
                if tim.ccmr1 & 0x8 and tim.running:  # OC1PE: at the next update event
                    period = tim.period_s(f)
                    k = math.floor((t - tim.epoch) / period + 1e-12) + 1
                    self.pwm_pending.append((tim.epoch + k * period, float(tim.ccr1)))
                else:
                    tim.ccr1_active = tim.ccr1
                    self._pwm_at(t)

    def settle(self, t: float) -> None:
        """The preloaded CCR1 values whose update event has come by ``t``."""
        while self.pwm_pending and self.pwm_pending[0][0] <= t:
            at, ccr = self.pwm_pending.popleft()
            self.units[TIM3].ccr1_active = int(ccr)
            self._pwm_at(at)

    def _pwm_width_us(self, ccr: float) -> float:
        """The pulse TIM3_CH1 puts on PA6 (PWM mode 1: high while CNT < CCR1, 18.3.9)."""
        tim = self.units[TIM3]
        gpio = self.chip.gpio
        pin_af1 = (gpio[0x00] >> 12) & 3 == 2 and (gpio[0x20] >> 24) & 0xF == 1
        pwm1 = (tim.ccmr1 >> 4) & 7 == 6
        if not (tim.running and tim.ccer & 1 and pin_af1 and pwm1):
            return 0.0
        return min(ccr, tim.arr_active + 1) / tim.freq(self.chip.sysclk) * 1e6

    def _pwm_at(self, t: float) -> None:
        width = self._pwm_width_us(self.units[TIM3].ccr1_active)
        if width != self.pwm_us:
            self.pwm_us = width
            self.set_pwm_us(width, t)
