"""The flash interface (RM0091 3): its registers (ACR, KEYR, SR, CR, AR) and the record page it
erases and programs (``mcu_emulator.flash``), the last 4 KB of flash read and written through
it."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from mcu_emulator.flash import PAGE_BYTES, Flash
from mcu_emulator.stm32.memory_map import FLASH_BASE, MMIO_FLASH, RECORD_BASE

if TYPE_CHECKING:
    import unicorn

    from mcu_emulator.stm32.chip import Stm32

FLASH_PROGRAM_S = 53.5e-6
"""Half-word programming time, typical (STM32F042 datasheet, tPROG)."""
FLASH_ERASE_S = 0.030
"""Page erase time (datasheet tERASE 20..40 ms)."""


class FlashInterface:
    """The flash controller's registers and its busy time; ``page`` is the magnet record's page
    (kept through resets), ``image`` the firmware's flash below it."""

    def __init__(self, chip: Stm32, page: Flash, image: bytes) -> None:
        self.chip = chip
        self.page = page
        self.image = image
        self.acr = 0
        self.cr = 0x80  # LOCK
        self.sr = 0
        self.ar = 0
        self.busy_until = -math.inf
        self.done = False
        """EOP: an erase or a programming ended since SR last cleared it."""
        self._key_step = 0

    def peek(self, off: int) -> int:
        if off == 0x0C:
            busy = self.chip.t < self.busy_until
            return self.sr | (1 if busy else 0) | (0 if busy or not self.done else 0x20)
        return {0x00: self.acr, 0x10: self.cr, 0x14: self.ar}.get(off, 0)

    def write(self, off: int, value: int) -> None:
        check = self.chip.check
        if off == 0x00:
            self.acr = value & 0x17
        elif off == 0x04:  # KEYR: KEY1 then KEY2 unlock (3.2.2); anything else locks till reset
            if self._key_step == 0 and value == 0x4567_0123:
                self._key_step = 1
            elif self._key_step == 1 and value == 0xCDEF_89AB:
                self._key_step = 0
                self.cr &= ~0x80
            else:
                self._key_step = 2
                check(False, "wrong flash key sequence (RM0091 3.2.2)")
        elif off == 0x0C:  # SR: write 1 to clear EOP, WRPRTERR, PGERR
            self.sr &= ~(value & 0x34)
            if value & 0x20:
                self.done = False
        elif off == 0x10:
            if self.cr & 0x80 and not value & 0x80:
                check(False, "FLASH_CR written while locked (RM0091 3.5.5)")
                return
            t = self.chip.t
            check(t >= self.busy_until or value == self.cr, "FLASH_CR changed while BSY")
            if value & 0x40 and value & 0x2:  # STRT with PER: erase the page at AR
                in_record = RECORD_BASE <= self.ar < RECORD_BASE + PAGE_BYTES
                check(in_record, f"erase of page {self.ar:#x}")
                if in_record:
                    self.page.erase()
                self.busy_until = t + FLASH_ERASE_S
                self.done = True
                value &= ~0x40
            self.cr = value
        elif off == 0x14:
            self.ar = value

    def mmio_read(self, _uc: unicorn.Uc, offset: int, size: int, _data: object) -> int:
        """A read of the last 4 KB of flash; it stalls while the flash is busy (3.2.2)."""
        addr = MMIO_FLASH + offset
        chip = self.chip
        chip.t = max(chip.t, self.busy_until)
        if addr >= RECORD_BASE:
            at = addr - RECORD_BASE
            page = self.page
            value = page.page[at] | (page.page[at + 1] << 8 if at + 1 < PAGE_BYTES else 0)
            if size == 4:
                value |= page.read16(at + 2) << 16
            return value & ((1 << (8 * size)) - 1)
        return int.from_bytes(self.image[addr - FLASH_BASE : addr - FLASH_BASE + size], "little")

    def mmio_write(
        self, _uc: unicorn.Uc, offset: int, size: int, value: int, _data: object
    ) -> None:
        """A half-word programmed into the record page (PG set, unlocked)."""
        addr = MMIO_FLASH + offset
        ok = self.cr & 1 and not self.cr & 0x80 and size == 2 and addr >= RECORD_BASE
        self.chip.check(bool(ok), f"flash write at {addr:#x} (size {size}) without PG or unlocked")
        if not ok:
            return
        at = addr - RECORD_BASE
        if self.page.read16(at) != 0xFFFF:
            self.sr |= 0x4  # PGERR: only an erased half-word is programmed (3.2.3)
        self.page.program16(at, value)
        self.busy_until = self.chip.t + FLASH_PROGRAM_S
        self.done = True
