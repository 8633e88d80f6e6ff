"""The STM32F042K6 that ``firmware/build/firmware.elf`` runs on: a Cortex-M0 (the Unicorn CPU
engine, instruction by instruction) and register models of the peripherals its port touches,
from the reference manual RM0091 (rev. 10), sections as cited.

One module a job: ``chip`` (the CPU, its time, and the bus glue routing each register access),
``memory_map``, ``elf``, ``rcc`` (clocks), ``flash_if`` (the flash interface and the record
page), ``usart`` (the servo line and the companion UART), ``dma``, ``timers`` (the microsecond
clock and the magnet's PWM) and ``iwdg`` (the watchdog). The UART bytes go to the servo bus
(``mcu_emulator.bus``) and out of the companion UART, TIM3's PWM to the EPM model, the flash
page to ``mcu_emulator.flash``: the devices the host-compiled core uses.

Each register write is checked against what RM0091 requires of it (``Stm32.violations``): a
peripheral written with its clock off, BRR or HDSEL written with the USART enabled, flash latency
too low for the clock, a DMA count written while the channel runs, a flash programmed while
locked.
"""

from mcu_emulator.stm32.chip import Stm32
from mcu_emulator.stm32.elf import Elf
from mcu_emulator.stm32.memory_map import (
    DMA1,
    FLASH_IF,
    GPIOA,
    IWDG,
    RCC,
    RETURN_MAGIC,
    TIM2,
    TIM3,
    USART1,
    USART2,
    ViolationError,
)

__all__ = [
    "DMA1",
    "FLASH_IF",
    "GPIOA",
    "IWDG",
    "RCC",
    "RETURN_MAGIC",
    "TIM2",
    "TIM3",
    "USART1",
    "USART2",
    "Elf",
    "Stm32",
    "ViolationError",
]
