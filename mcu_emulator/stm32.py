"""The STM32F042K6 that ``firmware/build/firmware.elf`` runs on: a Cortex-M0 (the Unicorn CPU
engine, instruction by instruction) and register models of the peripherals its port touches,
from the reference manual RM0091 (rev. 10), sections as cited.

Time is the CPU's: each instruction takes ``CYCLES_PER_INSTRUCTION`` cycles of SYSCLK (the clock
the RCC model gives, with ``clock_error``); a loop that polls a flag the hardware has not yet set
(a UART's TXE, RXNE or TC, FLASH BSY, IWDG SR) spins in steps of at most ``SPIN_STEP_S``; and
where the main loop has nothing to do before its next deadline (the core's
``board_next_deadline``) and no input comes, the time jumps there, as a loop sleeping until then
would. The UART bytes go to the servo bus (``mcu_emulator.bus``) and out of the companion UART,
TIM3's PWM to the EPM model, the flash page to ``mcu_emulator.flash``: the devices the
host-compiled core uses.

Each register write is checked against what RM0091 requires of it (``violations``): a peripheral
written with its clock off, BRR or HDSEL written with the USART enabled, flash latency too low
for the clock, a DMA count written while the channel runs, a flash programmed while locked.
"""

from __future__ import annotations

import math
import struct
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from mcu_emulator.bus import BusPort
from mcu_emulator.dynamixel import PacketDecoder
from mcu_emulator.flash import Flash

try:
    import unicorn
    from unicorn import arm_const as arm
except ImportError:  # pragma: no cover - the test extra installs it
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
HSI_HZ = 8_000_000.0
"""The internal RC oscillator the chip resets on (RM0091 6.2.2)."""
HSI48_HZ = 48_000_000.0
"""The internal 48 MHz oscillator (RM0091 6.2.3)."""
LSI_HZ = 40_000.0
"""The IWDG's low-speed RC, typical (30..50 kHz over voltage and temperature, datasheet)."""
HSI48_START_S = 5e-6
PLL_LOCK_S = 200e-6
FLASH_PROGRAM_S = 53.5e-6
"""Half-word programming time, typical (STM32F042 datasheet, tPROG)."""
FLASH_ERASE_S = 0.030
"""Page erase time (datasheet tERASE 20..40 ms)."""
IWDG_SYNC_S = 5 / LSI_HZ
"""PR and RLR updates take up to 5 LSI periods to reach the watchdog's domain (RM0091 25.3.4)."""
RX_TOLERANCE = 0.0333
"""The USART receiver's tolerance to a clock mismatch, 16x oversampling, ONEBIT = 0, BRR[3:0]
not 0 (RM0091 27.5.5, table 87: 3.33 %; 3.75 % when BRR[3:0] = 0)."""

FLASH_BASE = 0x0800_0000
FLASH_SIZE = 32 * 1024
RECORD_BASE = 0x0800_7C00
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


@dataclass
class Elf:
    """What the emulator needs of the ELF: the flash image and the symbols."""

    image: bytes
    symbols: dict[str, int]

    @classmethod
    def read(cls, path: Path) -> Elf:
        data = path.read_bytes()
        if data[:4] != b"\x7fELF" or data[4] != 1 or data[5] != 1:
            raise ValueError(f"{path}: not a 32-bit little-endian ELF")
        (e_phoff, e_shoff) = struct.unpack_from("<II", data, 28)
        (e_phentsize, e_phnum, e_shentsize, e_shnum) = struct.unpack_from("<HHHH", data, 42)
        image = bytearray(b"\xff" * FLASH_SIZE)
        for i in range(e_phnum):
            p_type, p_offset, _vaddr, p_paddr, p_filesz = struct.unpack_from(
                "<IIIII", data, e_phoff + i * e_phentsize
            )
            if p_type != 1 or p_filesz == 0:  # PT_LOAD with bytes in flash
                continue
            if not FLASH_BASE <= p_paddr < FLASH_BASE + FLASH_SIZE:
                raise ValueError(f"{path}: a segment outside flash at {p_paddr:#x}")
            at = p_paddr - FLASH_BASE
            image[at : at + p_filesz] = data[p_offset : p_offset + p_filesz]
        sections = [
            struct.unpack_from("<IIIIIIIIII", data, e_shoff + i * e_shentsize)
            for i in range(e_shnum)
        ]
        symbols: dict[str, int] = {}
        for sh in sections:
            if sh[1] != 2:  # SHT_SYMTAB
                continue
            strtab = sections[sh[6]]
            names = data[strtab[4] : strtab[4] + strtab[5]]
            for k in range(sh[5] // 16):
                st_name, st_value, _size, st_info = struct.unpack_from(
                    "<IIIB", data, sh[4] + 16 * k
                )
                name = names[st_name : names.index(b"\0", st_name)].decode()
                if name:  # a Thumb function's value has bit 0 set: its address has not
                    symbols[name] = st_value & ~1 if st_info & 0xF == 2 else st_value
        return cls(bytes(image), symbols)


def thumb_instructions(code: bytes) -> int:
    """Instructions in a run of Thumb code (a 32-bit one starts with 0b11101/11110/11111)."""
    n = i = 0
    while i + 1 < len(code):
        top = code[i + 1] >> 3
        i += 4 if top in (0b11101, 0b11110, 0b11111) else 2
        n += 1
    return n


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
        """When a flag the firmware may be polling next changes (inf when none will)."""
        times = [x for x in (self.tdr_loaded_at, self.shift_free_at) if x > t]
        if self.rx:
            times.append(self.rx[0][0])
        return min(times, default=math.inf)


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
        self.servo_port = servo_port
        self.set_pwm_us = set_pwm_us
        self.flash = flash
        self.companion_baud = companion_baud
        self.clock_error = clock_error
        self.lsi_hz = lsi_hz
        self.hsi48_starts = hsi48_starts
        self.pll_locks = pll_locks
        self.strict = strict
        self.t = now
        self.started_at = now
        self.violations: list[str] = []
        self.instructions = 0
        self.kicks: list[float] = []
        self.reset_requested: str | None = None
        self.fault: str | None = None
        # RCC (RM0091 6.4): reset values
        self.rcc = {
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
        self.flash_acr = 0
        self.flash_cr = 0x80  # LOCK
        self.flash_sr = 0
        self.flash_ar = 0
        self.flash_busy_until = -math.inf
        self._key_step = 0
        self.gpio = {
            0x00: 0x2800_0000,
            0x04: 0,
            0x08: 0x0C00_0000,
            0x0C: 0x2400_0000,
            0x20: 0,
            0x24: 0,
        }
        self.usart = {USART1: Uart("USART1", USART1), USART2: Uart("USART2", USART2)}
        self.dma = {ch: DmaChannel() for ch in range(1, 6)}
        self.tim = {TIM2: Timer(), TIM3: Timer()}
        self.pwm_pending: deque[tuple[float, float]] = deque()
        """CCR1 values written with preload on, and the update event they take effect at."""
        self.pwm_us = 0.0
        self.iwdg = {"pr": 0, "rlr": 0xFFF, "running": False, "unlocked": False}
        self.iwdg_reloaded_at = now
        self.iwdg_sync_until = -math.inf
        self._servo_tx: list[tuple[float, int]] = []
        self.servo_log: deque[tuple[float, bytes]] = deque(maxlen=4096)
        """The bursts sent on the servo line: (first byte's start, bytes)."""
        self._servo_decoder = PacketDecoder()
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
        uc.mmio_map(MMIO_FLASH, 0x1000, self._flash_read, None, self._flash_write, None)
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

    def run(self, until: float) -> None:
        """Execute up to the time ``until`` (s)."""
        uc = self._uc
        step = self.sym["board_step"]
        while self.t < until and self.reset_requested is None:
            self._watchdog()
            if self.reset_requested is not None:
                break
            if self.fault is not None:  # stuck: nothing runs, nothing kicks the watchdog
                self.t = min(until, self._watchdog_due())
                continue
            self._stop_at = min(until, self._watchdog_due())
            pc = uc.reg_read(arm.UC_ARM_REG_PC)
            try:
                if pc == step and not self._past_step:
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
        return min(wake, self._next_input(), self._watchdog_due())

    def _next_input(self) -> float:
        """When something the main loop would see arrives: a received byte, the TX DMA moving
        a byte (its count reaching 0 lets the port queue more), a PWM update."""
        times = [math.inf]
        u2 = self.usart[USART2]
        if u2.rx:
            times.append(u2.rx[0][0])
        tx = self.dma[4]
        if tx.loads:
            times.append(tx.loads[-1])
        return min(times)

    # ------------------------------------------------------------ clocks

    @property
    def sysclk(self) -> float:
        """SYSCLK (Hz) as the RCC selects it (RM0091 6.2.6), with the oscillators' error."""
        sws = (self.rcc[0x04] >> 2) & 3
        err = 1.0 + self.clock_error
        if sws == 3:
            return HSI48_HZ * err
        if sws == 2:
            mul = ((self.rcc[0x04] >> 18) & 0xF) + 2
            return HSI_HZ / 2 * min(mul, 16) * err
        return HSI_HZ * err

    def _check(self, ok: bool, what: str) -> None:
        if not ok:
            self.violations.append(f"{self.t:.6f} s: {what}")
            if self.strict:
                raise ViolationError(what)

    def _clocked(self, base: int) -> bool:
        """RM0091 6.4.6-6.4.8: a peripheral's registers need its clock enabled."""
        bit = {
            TIM2: (0x1C, 0),
            TIM3: (0x1C, 1),
            USART2: (0x1C, 17),
            USART1: (0x18, 14),
            DMA1: (0x14, 0),
            GPIOA: (0x14, 17),
        }.get(base)
        return bit is None or bool(self.rcc[bit[0]] >> bit[1] & 1)

    # ------------------------------------------------------------ register access

    def _read(self, _uc: unicorn.Uc, offset: int, size: int, base: int) -> int:
        addr = base + offset
        value = self._peek(addr)
        if addr in _POLLED:  # a flag a loop may be waiting for, or the clock it checks
            if addr == TIM2 + 0x24:
                self._stuck = 0  # a loop that checks the clock has a timeout
                if self._spinning:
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

    def _stuck_until_reset(self) -> None:
        """A UART flag read unchanged again and again, with no clock checked between and no
        change coming: a loop without a timeout waits for ever; only the watchdog ends it."""
        nxt = min(self.usart[USART1].next_change(self.t), self.usart[USART2].next_change(self.t))
        if nxt == math.inf:
            self.t = max(self.t, min(self._stop_at, self._watchdog_due()))

    def _spin(self, clock: bool = False) -> None:
        """A loop reads an unchanged flag again: its time goes on to the flag's next change, in
        steps of at most SPIN_STEP_S, so that a timeout it checks on the microsecond clock is
        seen on time (``clock``: it just read that clock). A flag that will not change (an
        oscillator that never starts) leaves the time to the loop's own instructions."""
        nxt = min(
            self.usart[USART1].next_change(self.t),
            self.usart[USART2].next_change(self.t),
            self.flash_busy_until if self.flash_busy_until > self.t else math.inf,
            self.iwdg_sync_until if self.iwdg_sync_until > self.t else math.inf,
        )
        if nxt == math.inf and not clock:
            return
        step = nxt - self.t if nxt - self.t <= SPIN_HORIZON_S else SPIN_STEP_S
        self.t = min(self.t + max(step, 0.0), self._stop_at)

    def _peek(self, addr: int) -> int:
        t = self.t
        base, off = addr & ~0x3FF, addr & 0x3FF
        if base == RCC:
            if off == 0x00:
                cr = self.rcc[0x00] & ~(1 << 25)
                return cr | (1 << 25 if t >= self.pll_ready_at else 0)
            if off == 0x34:
                cr2 = self.rcc[0x34] & ~(1 << 17)
                return cr2 | (1 << 17 if t >= self.hsi48_ready_at else 0)
            return self.rcc.get(off, 0)
        if base == FLASH_IF:
            busy = t < self.flash_busy_until
            if off == 0x0C:
                return (
                    self.flash_sr
                    | (1 if busy else 0)
                    | (0 if busy or not self._flash_done else 0x20)
                )
            return {0x00: self.flash_acr, 0x10: self.flash_cr, 0x14: self.flash_ar}.get(off, 0)
        if base == GPIOA:
            return self.gpio.get(off, 0)
        if base in (TIM2, TIM3):
            tim = self.tim[base]
            return {
                0x00: tim.cr1,
                0x18: tim.ccmr1,
                0x20: tim.ccer,
                0x24: tim.count(t, self.sysclk),
                0x28: tim.psc,
                0x2C: tim.arr,
                0x34: tim.ccr1,
            }.get(off, 0)
        if base == IWDG:
            if off == 0x0C:
                return 3 if t < self.iwdg_sync_until else 0
            return {0x04: self.iwdg["pr"], 0x08: self.iwdg["rlr"]}.get(off, 0)
        if base == DMA1:
            ch, reg = _dma_register(off)
            if ch is None:
                return 0
            c = self.dma[ch]
            if reg == 0x4:
                self._dma_tx(t)
                self._deliver_rx(t)
            return {0x0: c.ccr, 0x4: c.cndtr, 0x8: c.cpar, 0xC: c.cmar}[reg]
        if addr & ~0xFF in self.usart:
            u = self.usart[addr & ~0xFF]
            if not u.cr3 & 0x40:  # no DMA reads it
                u.receive(t)
            if off & 0xFF == 0x1C:  # ISR
                return (
                    (0x80 if u.txe(t) else 0) | (0x40 if u.tc(t) else 0) | (0x20 if u.rxne else 0)
                )
            if off & 0xFF == 0x24:  # RDR: reading clears RXNE (27.8.10)
                u.rxne = False
                return u.rdr
            return {0x00: u.cr1, 0x04: u.cr2, 0x08: u.cr3, 0x0C: u.brr}.get(off & 0xFF, 0)
        return 0

    def _write(self, _uc: unicorn.Uc, offset: int, size: int, value: int, base: int) -> None:
        addr = base + offset
        self._spinning = False
        self._polled.clear()
        blk, off = addr & ~0x3FF, addr & 0x3FF
        self._check(
            self._clocked(addr & ~0xFF if addr & ~0xFF in self.usart else blk),
            f"{addr:#010x} written with its clock off (RM0091 6.4)",
        )
        if blk == RCC:
            self._rcc_write(off, value)
        elif blk == FLASH_IF:
            self._flash_if_write(off, value)
        elif blk == GPIOA:
            self.gpio[off] = value
        elif blk in (TIM2, TIM3):
            self._timer_write(blk, off, value)
        elif blk == IWDG:
            self._iwdg_write(off, value)
        elif blk == DMA1:
            self._dma_write(off, value)
        elif addr & ~0xFF in self.usart:
            self._usart_write(self.usart[addr & ~0xFF], off & 0xFF, value)

    # ---- RCC (RM0091 6.4)

    def _rcc_write(self, off: int, value: int) -> None:
        t = self.t
        if off == 0x00:
            if value & (1 << 24) and not self.rcc[0x00] & (1 << 24):
                self.pll_ready_at = t + PLL_LOCK_S if self.pll_locks else math.inf
            if not value & (1 << 24):
                self.pll_ready_at = math.inf
            self.rcc[0x00] = (value & ~(1 << 25)) | 0x3  # HSI stays on and ready
        elif off == 0x34:
            if value & (1 << 16) and not self.rcc[0x34] & (1 << 16):
                self.hsi48_ready_at = t + HSI48_START_S if self.hsi48_starts else math.inf
            if not value & (1 << 16):
                self.hsi48_ready_at = math.inf
            self.rcc[0x34] = value & ~(1 << 17)
        elif off == 0x04:
            sw = value & 3
            ready = {0: True, 2: t >= self.pll_ready_at, 3: t >= self.hsi48_ready_at}.get(sw, False)
            # 6.4.2: SWS follows SW once the selected oscillator is ready; else it stays
            sws = sw if ready else (self.rcc[0x04] >> 2) & 3
            if ready and sw == 2:
                self._check(((value >> 15) & 3) in (0, 1), "PLL source not from the HSI")
            self.rcc[0x04] = (value & ~0xC) | (sws << 2)
            self._check(
                self.sysclk <= 24e6 * 1.05 or self.flash_acr & 7 >= 1,
                f"SYSCLK {self.sysclk / 1e6:.0f} MHz with no flash wait state (RM0091 3.5.1)",
            )
            for u in self.usart.values():  # a baud computed for another clock
                u.shift_free_at = min(u.shift_free_at, t)
        elif off == 0x24:
            if value & (1 << 24):  # RMVF clears the reset flags
                value &= 0x00FF_FFFF
            self.rcc[0x24] = value & ~(1 << 24)
        else:
            self.rcc[off] = value

    # ---- flash interface (RM0091 3.5) and the record page

    _flash_done = False

    def _flash_if_write(self, off: int, value: int) -> None:
        if off == 0x00:
            self.flash_acr = value & 0x17
        elif off == 0x04:  # KEYR: KEY1 then KEY2 unlock (3.2.2); anything else locks till reset
            if self._key_step == 0 and value == 0x4567_0123:
                self._key_step = 1
            elif self._key_step == 1 and value == 0xCDEF_89AB:
                self._key_step = 0
                self.flash_cr &= ~0x80
            else:
                self._key_step = 2
                self._check(False, "wrong flash key sequence (RM0091 3.2.2)")
        elif off == 0x0C:  # SR: write 1 to clear EOP, WRPRTERR, PGERR
            self.flash_sr &= ~(value & 0x34)
            if value & 0x20:
                self._flash_done = False
        elif off == 0x10:
            if self.flash_cr & 0x80 and not value & 0x80:
                self._check(False, "FLASH_CR written while locked (RM0091 3.5.5)")
                return
            self._check(
                self.t >= self.flash_busy_until or value == self.flash_cr,
                "FLASH_CR changed while BSY",
            )
            if value & 0x40 and value & 0x2:  # STRT with PER: erase the page at AR
                self._check(
                    RECORD_BASE <= self.flash_ar < RECORD_BASE + 1024,
                    f"erase of page {self.flash_ar:#x}",
                )
                if RECORD_BASE <= self.flash_ar < RECORD_BASE + 1024:
                    self.flash.erase()
                self.flash_busy_until = self.t + FLASH_ERASE_S
                self._flash_done = True
                value &= ~0x40
            self.flash_cr = value
        elif off == 0x14:
            self.flash_ar = value

    def _flash_read(self, _uc: unicorn.Uc, offset: int, size: int, _data: object) -> int:
        addr = MMIO_FLASH + offset
        self.t = max(self.t, self.flash_busy_until)  # a read stalls while it is busy (3.2.2)
        if addr >= RECORD_BASE:
            at = addr - RECORD_BASE
            value = self.flash.page[at] | (self.flash.page[at + 1] << 8 if at + 1 < 1024 else 0)
            if size == 4:
                value |= self.flash.read16(at + 2) << 16
            return value & ((1 << (8 * size)) - 1)
        return int.from_bytes(
            self.elf.image[addr - FLASH_BASE : addr - FLASH_BASE + size], "little"
        )

    def _flash_write(
        self, _uc: unicorn.Uc, offset: int, size: int, value: int, _data: object
    ) -> None:
        addr = MMIO_FLASH + offset
        ok = self.flash_cr & 1 and not self.flash_cr & 0x80 and size == 2 and addr >= RECORD_BASE
        self._check(bool(ok), f"flash write at {addr:#x} (size {size}) without PG or unlocked")
        if not ok:
            return
        at = addr - RECORD_BASE
        if self.flash.read16(at) != 0xFFFF:
            self.flash_sr |= 0x4  # PGERR: only an erased half-word is programmed (3.2.3)
        self.flash.program16(at, value)
        self.flash_busy_until = self.t + FLASH_PROGRAM_S
        self._flash_done = True

    # ---- GPIO, timers, PWM

    def _timer_write(self, base: int, off: int, value: int) -> None:
        tim, t, f = self.tim[base], self.t, self.sysclk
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

    def _pwm_width_us(self, ccr: float) -> float:
        """The pulse TIM3_CH1 puts on PA6 (PWM mode 1: high while CNT < CCR1, 18.3.9)."""
        tim = self.tim[TIM3]
        pin_af1 = (self.gpio[0x00] >> 12) & 3 == 2 and (self.gpio[0x20] >> 24) & 0xF == 1
        pwm1 = (tim.ccmr1 >> 4) & 7 == 6
        if not (tim.running and tim.ccer & 1 and pin_af1 and pwm1):
            return 0.0
        return min(ccr, tim.arr_active + 1) / tim.freq(self.sysclk) * 1e6

    def _pwm_at(self, t: float) -> None:
        width = self._pwm_width_us(self.tim[TIM3].ccr1_active)
        if width != self.pwm_us:
            self.pwm_us = width
            self.set_pwm_us(width, t)

    # ---- IWDG (RM0091 25)

    def _iwdg_write(self, off: int, value: int) -> None:
        w = self.iwdg
        if off == 0x00:
            key = value & 0xFFFF
            if key == 0xCCCC:
                w["running"] = True
                self.iwdg_reloaded_at = self.t
            elif key == 0xAAAA:
                self.iwdg_reloaded_at = self.t
                self.kicks.append(self.t)
            w["unlocked"] = key == 0x5555
        elif off in (0x04, 0x08):
            self._check(bool(w["unlocked"]), "IWDG PR/RLR written without the 0x5555 key (25.3.2)")
            if w["unlocked"]:
                w["pr" if off == 0x04 else "rlr"] = value & (0x7 if off == 0x04 else 0xFFF)
                self.iwdg_sync_until = self.t + IWDG_SYNC_S

    def watchdog_timeout_s(self) -> float:
        """(RLR + 1) counts at LSI / (4 x 2^PR)."""
        return (int(self.iwdg["rlr"]) + 1) * (4 << int(self.iwdg["pr"])) / self.lsi_hz

    def _watchdog_due(self) -> float:
        if not self.iwdg["running"]:
            return math.inf
        return self.iwdg_reloaded_at + self.watchdog_timeout_s()

    def _watchdog(self) -> None:
        if self.t >= self._watchdog_due():
            self.reset_requested = "watchdog"

    # ---- DMA (RM0091 10.4)

    def _dma_write(self, off: int, value: int) -> None:
        ch, reg = _dma_register(off)
        if ch is None:
            return
        c = self.dma[ch]
        if reg == 0x0:
            if value & 1 and not c.enabled:
                c.reload = c.cndtr
                if value & 0x10:  # memory to peripheral: USART2 TX
                    self._check(
                        c.cpar == USART2 + 0x28, f"DMA channel {ch} to {c.cpar:#x}, not USART2_TDR"
                    )
                    self._dma_start_tx(c)
                else:
                    self._check(
                        c.cpar == USART2 + 0x24,
                        f"DMA channel {ch} from {c.cpar:#x}, not USART2_RDR",
                    )
            if not value & 1:
                self._dma_tx(self.t)
                c.loads.clear()
            c.ccr = value
        else:
            self._check(not c.enabled, f"DMA channel {ch} register written while enabled (10.4.4)")
            if reg == 0x4:
                c.cndtr = value & 0xFFFF
            elif reg == 0x8:
                c.cpar = value
            else:
                c.cmar = value

    def _dma_start_tx(self, c: DmaChannel) -> None:
        """Memory to TDR as the transmitter frees it (27.5.15): the bytes are read now."""
        u = self.usart[USART2]
        ok = u.cr1 & 0x9 == 0x9 and u.cr3 & 0x80  # UE, TE, DMAT
        self._check(bool(ok), "TX DMA enabled with USART2's transmitter or DMAT off")
        data = self.read_ram(c.cmar, c.cndtr) if c.cndtr else b""
        f = self.sysclk
        for byte in data:
            load = (
                max(self.t, u.shift_free_at - u.byte_s(f)) if u.shift_free_at > self.t else self.t
            )
            c.loads.append(load)
            u.send(byte, load, f)

    def _dma_tx(self, t: float) -> None:
        c = self.dma[4]
        while c.loads and c.loads[0] <= t:
            c.loads.popleft()
            c.cndtr -= 1

    def _deliver_rx(self, t: float) -> None:
        u2 = self.usart[USART2]
        while u2.rx and u2.rx[0][0] <= t:
            _, byte = u2.rx.popleft()
            self._dma_rx(byte)

    def _dma_rx(self, byte: int) -> None:
        """A byte USART2 received into memory by channel 5 (circular, 10.3.6)."""
        c = self.dma[5]
        if not (c.enabled and self.usart[USART2].cr3 & 0x40 and c.reload):
            self.usart[USART2].lost += 1
            return
        at = c.cmar + (c.reload - c.cndtr)
        self.write_ram(at, bytes((byte,)))
        c.cndtr -= 1
        if c.cndtr == 0 and c.ccr & 0x20:
            c.cndtr = c.reload

    # ---- USARTs (RM0091 27)

    def _usart_write(self, u: Uart, off: int, value: int) -> None:
        t, f = self.t, self.sysclk
        if off == 0x00:
            if value & 0x4 and not u.cr1 & 0x4:
                u.re_since = t
                u.receive(t)
                u.rxne = False
            if not value & 0x4:
                u.re_since = math.inf
            if u is self.usart[USART1]:
                self._servo_flush()
            u.cr1 = value
        elif off == 0x04:
            self._check(not u.cr1 & 1, f"{u.name} CR2 written with UE set (27.8.2)")
            u.cr2 = value
        elif off == 0x08:
            self._check(
                not u.cr1 & 1 or (value ^ u.cr3) & 0x8 == 0,
                f"{u.name} HDSEL changed with UE set (27.8.3)",
            )
            u.cr3 = value
        elif off == 0x0C:
            self._check(not u.cr1 & 1, f"{u.name} BRR written with UE set (27.8.4)")
            self._check(value >= 16, f"{u.name} BRR {value} below 16 (27.5.4)")
            u.brr = value & 0xFFFF
        elif off == 0x20:  # ICR
            pass
        elif off == 0x28:  # TDR
            self._check(u.cr1 & 0x9 == 0x9, f"{u.name} TDR written with UE or TE off")
            if u is self.usart[USART1]:
                if self._servo_tx and t > u.shift_free_at:
                    self._servo_flush()
                self._check(
                    bool(u.cr3 & 0x8), "USART1 sends without HDSEL: the servo line is one wire"
                )
                u.send(value & 0xFF, t, f)
                start, byte = u.tx[-1]
                self._servo_tx.append((start, byte))
                if u.cr1 & 0x4:  # the receiver on: a half-duplex line echoes our own bytes
                    u.rx.append((start + u.byte_s(f), byte))
                u.tx.clear()
            else:
                u.send(value & 0xFF, t, f)

    def _servo_flush(self) -> None:
        """The bytes sent on the servo line as one burst to the servos, once they have left the
        pin; their answers come back at the servos' own bit rate, heard by the receiver while it
        is on and within its tolerance of our rate."""
        u = self.usart[USART1]
        if not self._servo_tx or self.t < u.shift_free_at:
            return
        f = self.sysclk
        ours = u.bit_rate(f)
        start = self._servo_tx[0][0]
        data = bytes(b for _, b in self._servo_tx)
        self._servo_tx.clear()
        self.servo_log.append((start, data))
        port = self.servo_port
        answer = port.bus.deliver(port.decoder, data, start, ours)
        port.busy_s += max(answer.end, u.shift_free_at) - start
        port.free_at = max(port.free_at, answer.end, u.shift_free_at)
        if not answer.data:
            return
        theirs = port.bus.answer_rate_bps(ours)
        byte_s = 10.0 / theirs
        for k, byte in enumerate(answer.data):
            arrives = answer.start + (k + 1) * byte_s
            if abs(theirs / ours - 1.0) > RX_TOLERANCE:
                u.lost += 1  # framing errors: nothing the receiver can read
                continue
            u.rx.append((arrives, byte))

    def receive_companion(self, t: float, byte: int) -> None:
        """A byte from the companion whose stop bit arrives at ``t``."""
        u = self.usart[USART2]
        if u.cr1 & 0x5 != 0x5 or t - 10.0 / self.companion_baud < u.re_since:
            u.lost += 1
            return
        if abs(u.bit_rate(self.sysclk) / self.companion_baud - 1.0) > RX_TOLERANCE:
            u.lost += 1
            return
        u.rx.append((t, byte))

    def _settle(self, t: float) -> None:
        """Bring what happened without the CPU up to ``t``: received bytes into memory, the TX
        DMA's count, PWM changes due, a finished servo burst."""
        self._deliver_rx(t)
        self._dma_tx(t)
        while self.pwm_pending and self.pwm_pending[0][0] <= t:
            at, ccr = self.pwm_pending.popleft()
            self.tim[TIM3].ccr1_active = int(ccr)
            self._pwm_at(at)
        self._servo_flush()

    def take_companion_tx(self, t: float) -> list[tuple[float, int]]:
        """The bytes USART2 started sending by ``t``, with their start times."""
        u = self.usart[USART2]
        out = [(s, b) for s, b in u.tx if s <= t]
        del u.tx[: len(out)]
        rate = u.bit_rate(self.sysclk)
        if out and abs(rate / self.companion_baud - 1.0) > RX_TOLERANCE:
            u.lost += len(out)  # the companion's receiver reads framing errors
            return []
        return out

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


def _dma_register(off: int) -> tuple[int | None, int]:
    """Channel (1..5) and register offset (0 CCR, 4 CNDTR, 8 CPAR, C CMAR) of a DMA address."""
    if off < 0x08:
        return None, off
    ch, reg = divmod(off - 0x08, 20)
    if ch >= 5 or reg > 0xC:
        return None, reg
    return ch + 1, reg
