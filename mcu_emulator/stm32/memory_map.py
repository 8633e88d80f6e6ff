"""The STM32F042K6's memory map (RM0091 2.2.2, table 1) as the emulator lays it out: flash, RAM,
the scratch stack beyond it, and the base addresses of the peripherals the firmware's port
touches."""

from __future__ import annotations

FLASH_BASE = 0x0800_0000
FLASH_SIZE = 32 * 1024
RECORD_BASE = 0x0800_7C00
"""The magnet record's page (``mcu_emulator.flash.PAGE_BYTES``), the last of the flash."""
MMIO_FLASH = 0x0800_7000
"""The last 4 KB of flash are mapped through callbacks (the record page's writes are the flash
controller's); the code must end below it."""
RAM_BASE = 0x2000_0000
RAM_SIZE = 6 * 1024
SCRATCH_TOP = RAM_BASE + 8 * 1024
"""Past the chip's 6 KB: the stack the emulator calls core functions on (never the board's)."""
RETURN_MAGIC = SCRATCH_TOP - 0x100
STACK_PAINT = 0xA5

TIM2, TIM3 = 0x4000_0000, 0x4000_0400
IWDG = 0x4000_3000
USART2, USART1 = 0x4000_4400, 0x4001_3800
DMA1 = 0x4002_0000
RCC = 0x4002_1000
FLASH_IF = 0x4002_2000
GPIOA = 0x4800_0000


class ViolationError(Exception):
    """A register written against RM0091 (raised only when ``strict``)."""
