"""The independent watchdog (RM0091 25): its keys, prescaler and reload, run from the LSI."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mcu_emulator.stm32.chip import Stm32

LSI_HZ = 40_000.0
"""The IWDG's low-speed RC, typical (30..50 kHz over voltage and temperature, datasheet)."""
IWDG_SYNC_S = 5 / LSI_HZ
"""PR and RLR updates take up to 5 LSI periods to reach the watchdog's domain (RM0091 25.3.4)."""


class Iwdg:
    """PR, RLR, whether it runs and is unlocked for PR/RLR (key 0x5555), and when it was last
    reloaded (s); ``kicks`` are the times of the reloads the firmware wrote (key 0xAAAA)."""

    def __init__(self, chip: Stm32, lsi_hz: float, now: float) -> None:
        self.chip = chip
        self.lsi_hz = lsi_hz
        self.pr = 0
        self.rlr = 0xFFF
        self.running = False
        self.unlocked = False
        self.reloaded_at = now
        self.sync_until = -math.inf
        self.kicks: list[float] = []

    def peek(self, off: int) -> int:
        if off == 0x0C:
            return 3 if self.chip.t < self.sync_until else 0
        return {0x04: self.pr, 0x08: self.rlr}.get(off, 0)

    def write(self, off: int, value: int) -> None:
        t = self.chip.t
        if off == 0x00:
            key = value & 0xFFFF
            if key == 0xCCCC:
                self.running = True
                self.reloaded_at = t
            elif key == 0xAAAA:
                self.reloaded_at = t
                self.kicks.append(t)
            self.unlocked = key == 0x5555
        elif off in (0x04, 0x08):
            self.chip.check(self.unlocked, "IWDG PR/RLR written without the 0x5555 key (25.3.2)")
            if self.unlocked:
                if off == 0x04:
                    self.pr = value & 0x7
                else:
                    self.rlr = value & 0xFFF
                self.sync_until = t + IWDG_SYNC_S

    def timeout_s(self) -> float:
        """(RLR + 1) counts at LSI / (4 x 2^PR)."""
        return (self.rlr + 1) * (4 << self.pr) / self.lsi_hz

    def due(self) -> float:
        """When it resets the chip unless reloaded before (inf while it is not running)."""
        if not self.running:
            return math.inf
        return self.reloaded_at + self.timeout_s()
