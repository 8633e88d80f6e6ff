"""The emulated STM32's USART model: when a flag the firmware polls next changes."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from mcu_emulator.stm32 import USART2
from mcu_emulator.stm32.usart import Uart

times = st.floats(0.0, 1.0, allow_nan=False)


@given(arrivals=st.lists(times, max_size=8), loaded=times, free=times, t=times)
def test_the_next_change_of_a_flag_is_after_now_or_never(arrivals, loaded, free, t):
    """Bytes that arrived by ``t`` (a DMA-read receiver keeps them until the CPU's slice ends)
    are no change to come: a polling loop waiting for "the next change" must see time move."""
    uart = Uart("USART2", USART2, tdr_loaded_at=loaded, shift_free_at=free)
    uart.rx.extend((at, 0x55) for at in sorted(arrivals))
    later = [x for x in [*arrivals, loaded, free] if x > t]
    assert uart.next_change(t) == min(later, default=math.inf)
