"""The chip: the Cortex-M0 (the Unicorn CPU engine, instruction by instruction), its memory, and
the bus glue that routes each register access to its peripheral's model.

Time is the CPU's: each instruction takes ``CYCLES_PER_INSTRUCTION`` cycles of SYSCLK (the clock
the RCC model gives, with ``clock_error``); a loop that polls a flag the hardware has not yet set
(a UART's TXE, RXNE or TC, FLASH BSY, IWDG SR) spins in steps of at most ``SPIN_STEP_S``; and
where the main loop has nothing to do before its next deadline (the core's
``board_next_deadline``) and no input comes, the time jumps there, as a loop sleeping until then
would.
"""

from __future__ import annotations

import math
import struct
from collections import deque
from collections.abc import Callable

from mcu_emulator.bus import BusPort
from mcu_emulator.flash import Flash
from mcu_emulator.stm32.dma import Dma
from mcu_emulator.stm32.elf import Elf, thumb_instructions
from mcu_emulator.stm32.flash_if import FlashInterface
from mcu_emulator.stm32.iwdg import LSI_HZ, Iwdg
from mcu_emulator.stm32.memory_map import (
    DMA1,
    FLASH_BASE,
    FLASH_IF,
    GPIOA,
    IWDG,
    MMIO_FLASH,
    RAM_BASE,
    RAM_SIZE,
    RCC,
    RETURN_MAGIC,
    SCRATCH_TOP,
    STACK_PAINT,
    TIM2,
    TIM3,
    USART1,
    USART2,
    ViolationError,
)
from mcu_emulator.stm32.rcc import Rcc
from mcu_emulator.stm32.timers import Timers
from mcu_emulator.stm32.usart import CompanionUart, ServoUart, Uart

try:
    import unicorn
    from unicorn import arm_const as arm
except ImportError:  # pragma: no cover - the sim extra installs it
    unicorn = None

CYCLES_PER_INSTRUCTION = 1.5
"""An average for the firmware's code on the Cortex-M0 at 48 MHz: ALU 1 cycle, loads and stores
2, taken branches 3 (ARM DDI 0432C table 3-1), one flash wait state (RM0091 3.5.1) half hidden by
the prefetch buffer."""
SPIN_STEP_S = 5e-6
"""The most a polling loop's wait advances the time per read of an unchanged flag."""
SPIN_HORIZON_S = 1e-3
"""A change this close is waited for in one step: no loop of the firmware times out sooner than
3 ms (its bus timeout) after the activity it waits on."""
STUCK_READS = 100
"""Reads of an unchanged UART flag, no clock read between, after which the loop is stuck."""

_POLLED = frozenset(
    {
        RCC + 0x00,
        RCC + 0x04,
        RCC + 0x34,
        FLASH_IF + 0x0C,
        IWDG + 0x0C,
        USART1 + 0x1C,
        USART2 + 0x1C,
        TIM2 + 0x24,
    }
)
"""Registers a loop may poll (ready flags, status registers, the microsecond clock)."""


class Stm32:
    """The chip: CPU, memory and peripherals, run up to a time by ``run``.

    Parameters
    ----------
    elf:
        The firmware to flash.
    servo_port:
        The board's master port on the servo bus (``ServoBus.port``).
    set_pwm_us:
        The EPM's input: the pulse width (us, 0 = none) from a time (s).
    flash:
        The magnet record's page (kept through resets).
    companion_baud:
        The bit rate the companion's end of the UART runs at.
    clock_error:
        The internal oscillators' error (fraction: 0.02 = 2 % fast).
    """

    def __init__(
        self,
        elf: Elf,
        servo_port: BusPort,
        set_pwm_us: Callable[[float, float], None],
        flash: Flash,
        *,
        companion_baud: float = 115200.0,
        clock_error: float = 0.0,
        lsi_hz: float = LSI_HZ,
        hsi48_starts: bool = True,
        pll_locks: bool = True,
        power_on: bool = True,
        now: float = 0.0,
        strict: bool = False,
    ) -> None:
        if unicorn is None:
            raise RuntimeError("the CPU engine is missing: pip install 'payload-ctrl[sim]'")
        self.elf = elf
        self.sym = elf.symbols
        self.strict = strict
        self.t = now
        self.violations: list[str] = []
        self.instructions = 0
        self.reset_requested: str | None = None
        self.fault: str | None = None
        self.servo_log: deque[tuple[float, bytes]] = deque(maxlen=4096)
        """The bursts sent on the servo line: (first byte's start, bytes)."""
        self.rcc = Rcc(
            self,
            clock_error=clock_error,
            hsi48_starts=hsi48_starts,
            pll_locks=pll_locks,
            power_on=power_on,
        )
        self.flash_if = FlashInterface(self, flash, elf.image)
        self.gpio = {
            0x00: 0x2800_0000,
            0x04: 0,
            0x08: 0x0C00_0000,
            0x0C: 0x2400_0000,
            0x20: 0,
            0x24: 0,
        }
        self.servo_uart = ServoUart("USART1", USART1, port=servo_port, log=self.servo_log)
        self.companion_uart = CompanionUart("USART2", USART2, companion_baud=companion_baud)
        self.usart: dict[int, Uart] = {USART1: self.servo_uart, USART2: self.companion_uart}
        self.dma = Dma(self)
        self.tim = Timers(self, set_pwm_us)
        self.iwdg = Iwdg(self, lsi_hz, now)
        self._spinning = False
        self._stuck = 0
        self._polled: dict[int, int] = {}
        """The last value each pollable register read (cleared by any other access)."""
        self._stop_at = math.inf
        self._past_step = False
        self.passes = 0
        """Main-loop passes (calls of board_step)."""
        self.idle_until = -math.inf
        """While the main loop idles at board_step: when it next has work (s)."""
        self._block_cost: dict[int, int] = {}
        self._calling = False
        self._uc = self._cpu()
        self._reset_cpu()

    # ------------------------------------------------------------ the CPU

    def _cpu(self) -> unicorn.Uc:
        uc = unicorn.Uc(unicorn.UC_ARCH_ARM, unicorn.UC_MODE_THUMB | unicorn.UC_MODE_MCLASS)
        uc.ctl_set_cpu_model(arm.UC_CPU_ARM_CORTEX_M0)
        image = self.elf.image
        end = max((i for i, b in enumerate(image) if b != 0xFF), default=0)
        if FLASH_BASE + end >= MMIO_FLASH:
            raise ValueError("the firmware reaches into the last 4 KB of flash")
        uc.mem_map(FLASH_BASE, MMIO_FLASH - FLASH_BASE, unicorn.UC_PROT_READ | unicorn.UC_PROT_EXEC)
        uc.mem_write(FLASH_BASE, image[: MMIO_FLASH - FLASH_BASE])
        flash_if = self.flash_if
        uc.mmio_map(MMIO_FLASH, 0x1000, flash_if.mmio_read, None, flash_if.mmio_write, None)
        uc.mem_map(RAM_BASE, SCRATCH_TOP - RAM_BASE)
        for base in (TIM2, IWDG, USART2 & ~0xFFF, USART1 & ~0xFFF, DMA1, RCC, FLASH_IF, GPIOA):
            # each 4 KB page through callbacks told its base
            uc.mmio_map(base, 0x1000, self._read, base, self._write, base)
        uc.hook_add(unicorn.UC_HOOK_BLOCK, self._block)
        step = self.sym["board_step"]
        uc.hook_add(unicorn.UC_HOOK_CODE, self._at_step, begin=step, end=step)
        return uc

    def _at_step(self, uc: unicorn.Uc, _address: int, _size: int, _data: object) -> None:
        """The main loop's pass reaches board_step: stop there (before it runs) for ``run`` to
        see whether the loop idles, unless ``run`` just let it pass."""
        if self._calling:
            return
        if self._past_step:
            self._past_step = False
            self.passes += 1
            return
        uc.emu_stop()

    def _reset_cpu(self) -> None:
        uc = self._uc
        uc.mem_write(RAM_BASE, bytes(RAM_SIZE))
        low, high = self.sym["_sstack"], self.sym["_estack"]
        uc.mem_write(low, bytes([STACK_PAINT]) * (high - low))
        sp, pc = struct.unpack_from("<II", self.elf.image, 0)
        uc.reg_write(arm.UC_ARM_REG_SP, sp)
        uc.reg_write(arm.UC_ARM_REG_PC, pc & ~1)

    def _block(self, uc: unicorn.Uc, address: int, size: int, _data: object) -> None:
        if self._calling:
            return
        n = self._block_cost.get(address)
        if n is None:
            n = self._block_cost[address] = thumb_instructions(bytes(uc.mem_read(address, size)))
        self.instructions += n
        self.t += n * CYCLES_PER_INSTRUCTION / self.sysclk
        if self.t >= self._stop_at:
            uc.emu_stop()

    def call(self, name: str, *args: int) -> int:
        """Run the firmware's function ``name`` (at most four word arguments) on a scratch
        stack and return r0; the CPU's state and the time are left as they were."""
        uc = self._uc
        saved = uc.context_save()
        self._calling = True
        try:
            for reg, value in zip(
                (arm.UC_ARM_REG_R0, arm.UC_ARM_REG_R1, arm.UC_ARM_REG_R2, arm.UC_ARM_REG_R3),
                args,
                strict=False,
            ):
                uc.reg_write(reg, value)
            uc.reg_write(arm.UC_ARM_REG_SP, SCRATCH_TOP - 0x200)
            uc.reg_write(arm.UC_ARM_REG_LR, RETURN_MAGIC | 1)
            uc.emu_start(self.sym[name] | 1, RETURN_MAGIC, count=100_000)
            result: int = uc.reg_read(arm.UC_ARM_REG_R0)
        finally:
            self._calling = False
            uc.context_restore(saved)
        return result

    def read_ram(self, address: int, n: int) -> bytes:
        return bytes(self._uc.mem_read(address, n))

    def write_ram(self, address: int, data: bytes) -> None:
        self._uc.mem_write(address, data)

    def run(self, until: float, to_pass_end: bool = False) -> None:
        """Execute up to the time ``until`` (s); with ``to_pass_end``, stop sooner where the
        main loop next reaches board_step (between two passes)."""
        uc = self._uc
        step = self.sym["board_step"]
        while self.t < until and self.reset_requested is None:
            if self.t >= self.iwdg.due():
                self.reset_requested = "watchdog"
                break
            if self.fault is not None:  # stuck: nothing runs, nothing kicks the watchdog
                self.t = min(until, self.iwdg.due())
                continue
            self._stop_at = min(until, self.iwdg.due())
            pc = uc.reg_read(arm.UC_ARM_REG_PC)
            try:
                if pc == step and not self._past_step:
                    if to_pass_end:
                        break
                    wake = self.idle_until = self._wake()
                    if wake > self.t:  # the loop idles until then: its pass's `now` (r1) too
                        self.t = min(wake, until)
                        now = self.tim[TIM2].count(self.t, self.sysclk) & 0xFFFF_FFFF
                        uc.reg_write(arm.UC_ARM_REG_R1, now)
                        if wake > until:
                            break
                    self.idle_until = -math.inf
                    self._past_step = True  # the hook lets this pass's board_step run
                uc.emu_start(pc | 1, 0)
            except unicorn.UcError as exc:
                self.fault = f"{exc} at {uc.reg_read(arm.UC_ARM_REG_PC):#010x}"
        self._settle(min(self.t, until))

    def halt_until(self, t: float) -> float:
        """The emulation fell behind the wall clock: the CPU stands still from now to ``t`` (s)
        between two passes, as if held by a debugger with the watchdog frozen (DBGMCU_APB1_FZ
        DBG_IWDG_STOP, RM0091's debug support chapter); its microsecond clock, UARTs and DMA run
        on, so the next pass sees a long one. Returns the time skipped (s); nothing when not
        between two passes."""
        at_pass = self._uc.reg_read(arm.UC_ARM_REG_PC) == self.sym["board_step"]
        if t <= self.t or not at_pass or self._past_step or self.reset_requested is not None:
            return 0.0
        skipped = t - self.t
        self.iwdg.reloaded_at += skipped
        self.iwdg.sync_until += skipped
        self.t = t
        self._settle(t)
        return skipped

    def _wake(self) -> float:
        """At board_step's entry with no byte received (r3 = 0): the core's next deadline or the
        next input, whichever comes first (now when bytes came or the deadline is due)."""
        uc = self._uc
        if uc.reg_read(arm.UC_ARM_REG_R3) != 0:
            return self.t
        board = uc.reg_read(arm.UC_ARM_REG_R0)
        due_us = self.call("board_next_deadline", board)
        now_us = uc.reg_read(arm.UC_ARM_REG_R1)
        ahead = ((due_us - now_us + 0x8000_0000) & 0xFFFF_FFFF) - 0x8000_0000
        if ahead <= 0:
            return self.t
        wake = self.t + ahead / self.tim[TIM2].freq(self.sysclk)
        return min(wake, self._next_input(), self.iwdg.due())

    def _next_input(self) -> float:
        """When something the main loop would see arrives: a received byte, the TX DMA moving
        a byte (its count reaching 0 lets the port queue more), a PWM update."""
        times = [math.inf]
        u2 = self.companion_uart
        if u2.rx:
            times.append(u2.rx[0][0])
        tx_moved = self.dma.next_tx_move()
        if tx_moved is not None:
            times.append(tx_moved)
        return min(times)

    # ------------------------------------------------------------ clocks

    @property
    def sysclk(self) -> float:
        """SYSCLK (Hz): ``Rcc.sysclk``."""
        return self.rcc.sysclk

    def check(self, ok: bool, what: str) -> None:
        """Record ``what`` as a violation of RM0091 unless ``ok`` (raise when ``strict``)."""
        if not ok:
            self.violations.append(f"{self.t:.6f} s: {what}")
            if self.strict:
                raise ViolationError(what)

    # ------------------------------------------------------------ register access

    def _read(self, _uc: unicorn.Uc, offset: int, size: int, base: int) -> int:
        addr = base + offset
        value = self._peek(addr)
        if addr in _POLLED:  # a flag a loop may be waiting for, or the clock it checks
            if addr == TIM2 + 0x24:
                self._stuck = 0  # a loop that checks the clock has a timeout
                if self._spinning and not self._flag_changed():
                    self._spin(clock=True)
                    value = self._peek(addr)
            elif self._polled.get(addr) == value:
                self._stuck += 1
                if self._stuck > STUCK_READS and addr in (USART1 + 0x1C, USART2 + 0x1C):
                    self._stuck_until_reset()
                self._spin()
                value = self._peek(addr)
                self._spinning = True
            else:
                self._spinning = False
            self._polled[addr] = value
        else:
            self._spinning = False
            self._polled.clear()
            self._stuck = 0
        return value & ((1 << (8 * size)) - 1)

    def _flag_changed(self) -> bool:
        """Whether a flag the loop polls has changed since it last read it (a byte arrived in
        the instructions between): the loop sees it at its next read, so its clock read must
        not wait on for the change after it (that byte would be overwritten, lost)."""
        return any(self._peek(a) != v for a, v in self._polled.items() if a != TIM2 + 0x24)

    def _stuck_until_reset(self) -> None:
        """A UART flag read unchanged again and again, with no clock checked between and no
        change coming: a loop without a timeout waits for ever; only the watchdog ends it."""
        nxt = min(self.usart[USART1].next_change(self.t), self.usart[USART2].next_change(self.t))
        if nxt == math.inf:
            self.t = max(self.t, min(self._stop_at, self.iwdg.due()))

    def _spin(self, clock: bool = False) -> None:
        """A loop reads an unchanged flag again: its time goes on to the flag's next change, in
        steps of at most SPIN_STEP_S, so that a timeout it checks on the microsecond clock is
        seen on time (``clock``: it just read that clock). A flag that will not change (an
        oscillator that never starts) leaves the time to the loop's own instructions."""
        nxt = min(
            self.usart[USART1].next_change(self.t),
            self.usart[USART2].next_change(self.t),
            self.flash_if.busy_until if self.flash_if.busy_until > self.t else math.inf,
            self.iwdg.sync_until if self.iwdg.sync_until > self.t else math.inf,
        )
        if nxt == math.inf and not clock:
            return
        step = nxt - self.t if nxt - self.t <= SPIN_HORIZON_S else SPIN_STEP_S
        self.t = min(self.t + max(step, 0.0), self._stop_at)

    def _peek(self, addr: int) -> int:
        """A register's value now, as the peripheral that answers at ``addr`` gives it."""
        t = self.t
        base, off = addr & ~0x3FF, addr & 0x3FF
        if base == RCC:
            return self.rcc.peek(off)
        if base == FLASH_IF:
            return self.flash_if.peek(off)
        if base == GPIOA:
            return self.gpio.get(off, 0)
        if base in (TIM2, TIM3):
            return self.tim[base].peek(off, t, self.sysclk)
        if base == IWDG:
            return self.iwdg.peek(off)
        if base == DMA1:
            return self.dma.peek(off)
        if addr & ~0xFF in self.usart:
            return self.usart[addr & ~0xFF].peek(off & 0xFF, t)
        return 0

    def _write(self, _uc: unicorn.Uc, offset: int, size: int, value: int, base: int) -> None:
        addr = base + offset
        self._spinning = False
        self._polled.clear()
        blk, off = addr & ~0x3FF, addr & 0x3FF
        self.check(
            self.rcc.clocked(addr & ~0xFF if addr & ~0xFF in self.usart else blk),
            f"{addr:#010x} written with its clock off (RM0091 6.4)",
        )
        if blk == RCC:
            self.rcc.write(off, value)
        elif blk == FLASH_IF:
            self.flash_if.write(off, value)
        elif blk == GPIOA:
            self.gpio[off] = value
        elif blk in (TIM2, TIM3):
            self.tim.write(blk, off, value)
        elif blk == IWDG:
            self.iwdg.write(off, value)
        elif blk == DMA1:
            self.dma.write(off, value)
        elif addr & ~0xFF in self.usart:
            self.usart[addr & ~0xFF].write(off & 0xFF, value, self.t, self.sysclk, self.check)

    def _settle(self, t: float) -> None:
        """Bring what happened without the CPU up to ``t``: received bytes into memory, the TX
        DMA's count, PWM changes due, a finished servo burst."""
        self.dma.deliver_rx(t)
        self.dma.tx_moved(t)
        self.tim.settle(t)
        self.servo_uart.flush(self.t, self.sysclk)

    # ------------------------------------------------------------ the companion's end

    def receive_companion(self, t: float, byte: int) -> None:
        """A byte from the companion whose stop bit arrives at ``t``."""
        self.companion_uart.from_companion(t, byte, self.sysclk)

    def take_companion_tx(self, t: float) -> list[tuple[float, int]]:
        """The bytes USART2 started sending by ``t``, with their start times."""
        return self.companion_uart.to_companion(t, self.sysclk)

    def stack_used(self) -> int:
        """The deepest the stack has been since reset (bytes): the painted bytes it overwrote."""
        low, high = self.sym["_sstack"], self.sym["_estack"]
        ram = self.read_ram(low, high - low)
        untouched = next((i for i, b in enumerate(ram) if b != STACK_PAINT), len(ram))
        return len(ram) - untouched

    def register(self, addr: int) -> int:
        """A register as the firmware would read it now (no side effects on RDR and CNDTR)."""
        if addr & ~0xFF in self.usart and addr & 0xFF == 0x24:
            return self.usart[addr & ~0xFF].rdr
        return self._peek(addr)
