"""The cross-built firmware.elf executed instruction by instruction on the emulated STM32F042
(mcu_emulator.stm32, the Unicorn CPU engine): the registers it writes against RM0091, the servo
and companion bit rates, the oscillators failing, the golden vectors, a capture, a reset with the
magnet record, the watchdog, the stack, and an MCU clock off by a few per cent."""

from __future__ import annotations

import itertools
import shutil
from pathlib import Path

import pytest

from mcu_emulator.ax12 import Addr, baud_of
from mcu_emulator.binary import BinaryFirmware, build_elf
from mcu_emulator.board import BoardModel
from mcu_emulator.dynamixel import encode_sync_write
from mcu_emulator.firmware import FIRMWARE_VERSION, FirmwareConfig
from mcu_emulator.stm32 import DMA1, GPIOA, IWDG, RCC, TIM2, TIM3, USART1, USART2, Elf, Stm32
from payload_ctrl.board.framing import encode
from payload_ctrl.board.protocol import (
    ArmCommand,
    InfoRequest,
    MagnetCommand,
    MagnetOp,
    MagnetReport,
    ParkCommand,
    Ping,
    StatusBits,
)
from payload_ctrl.config import BAUD_RATES
from tests.board.test_protocol import GOLDEN_MESSAGES, VECTORS
from tests.emulator.sim import SimCompanion

pytestmark = pytest.mark.skipif(
    shutil.which("arm-none-eabi-gcc") is None,
    reason="no arm-none-eabi-gcc: `make firmware` installs it",
)
CONFIG = FirmwareConfig.for_arm()
PARK = CONFIG.park_ticks
AWAY = (600, 700, 300)
SERVO_BPS = baud_of(16)  # 2,000,000 / 17


@pytest.fixture(scope="module")
def elf(tmp_path_factory: pytest.TempPathFactory) -> Elf:
    return Elf.read(build_elf(tmp_path_factory.mktemp("firmware")))


def booted(elf: Elf, seconds: float = 0.3, **board: object) -> SimCompanion:
    chip = dict(board.pop("chip", {}), elf=elf)  # type: ignore[call-overload]
    model = BoardModel(start_ticks=PARK, firmware_kind="binary", chip=chip, **board)  # type: ignore[arg-type]
    sim = SimCompanion(model)
    sim.run(seconds)
    return sim


def chip_of(sim: SimCompanion) -> Stm32:
    fw = sim.board.firmware
    assert isinstance(fw, BinaryFirmware) and fw.chip is not None
    return fw.chip


# ---------------------------------------------------------------- registers against RM0091


def test_boot_writes_every_register_as_rm0091_requires_for_its_setting(elf):
    sim = booted(elf)
    chip = chip_of(sim)
    reg = chip.register
    assert chip.violations == []
    assert (reg(RCC + 0x04) >> 2) & 3 == 3 and chip.sysclk == 48e6  # SWS: HSI48
    assert reg(0x4002_2000) & 7 == 1  # FLASH_ACR: one wait state above 24 MHz (3.5.1)
    # the servo line: USART1 single-wire half-duplex (27.5.14) on PA9, AF1, open-drain
    assert reg(USART1 + 0x08) & 0x8
    assert (reg(GPIOA + 0x00) >> 18) & 3 == 2 and (reg(GPIOA + 0x24) >> 4) & 0xF == 1
    assert reg(GPIOA + 0x04) >> 9 & 1
    assert chip.sysclk / reg(USART1 + 0x0C) == pytest.approx(SERVO_BPS, rel=0.005)
    # the companion: USART2 with DMA both ways, RX circular into the ring (10.3.6)
    assert chip.sysclk / reg(USART2 + 0x0C) == pytest.approx(115200, rel=0.005)
    assert reg(USART2 + 0x08) & 0xC0 == 0xC0
    rx, tx = chip.dma[5], chip.dma[4]
    assert rx.ccr & 0xB1 == 0xA1 and rx.cpar == USART2 + 0x24 and rx.reload == 256
    assert tx.cpar == USART2 + 0x28
    assert reg(DMA1 + 0x08 + 20 * 4) == rx.ccr
    # TIM2 counts microseconds; TIM3 is the EPM's 50 Hz PWM, 1 us a count, on PA6 AF1
    assert chip.tim[TIM2].freq(chip.sysclk) == 1e6
    tim3 = chip.tim[TIM3]
    assert tim3.period_s(chip.sysclk) == pytest.approx(0.020) and tim3.freq(chip.sysclk) == 1e6
    assert (reg(TIM3 + 0x18) >> 4) & 7 == 6 and reg(TIM3 + 0x18) & 0x8  # PWM mode 1, preload
    assert chip.tim.pwm_us == CONFIG.epm_neutral_us
    # the IWDG: LSI / 32, reload 625: 0.5 s, 0.40 .. 0.67 s over the LSI's 30 .. 50 kHz
    assert reg(IWDG + 0x04) == 3 and reg(IWDG + 0x08) == 625
    timeouts = []
    for lsi in (30e3, 40e3, 50e3):
        chip.iwdg.lsi_hz = lsi
        timeouts.append(chip.iwdg.timeout_s())
    assert timeouts == pytest.approx([0.6675, 0.5008, 0.4006], abs=1e-3)


@pytest.mark.parametrize(
    ("companion", "servo_register"),
    # every companion rate the configuration takes, each beside a servo Baud Rate register
    list(zip(BAUD_RATES, (207, 16, 103, 3, 34, 1), strict=True)),
)
def test_both_uarts_run_within_half_a_per_cent_of_the_rate_they_are_built_for(
    tmp_path: Path, companion: int, servo_register: int
):
    """The servos' rate is 2,000,000 / (register + 1) (e-Manual); 16 is its "115200" entry and
    117,647 bit/s in truth: the old BRR 417 was 2.16 % slow of it."""
    built = Elf.read(build_elf(tmp_path, BAUD=companion, SERVO_BAUD_REGISTER=servo_register))
    sim = booted(built, 0.02, baud_bps=float(companion))
    chip = chip_of(sim)
    servo_rate = chip.sysclk / chip.register(USART1 + 0x0C)
    companion_rate = chip.sysclk / chip.register(USART2 + 0x0C)
    assert servo_rate == pytest.approx(baud_of(servo_register), rel=0.005)
    assert companion_rate == pytest.approx(companion, rel=0.005)
    assert chip.violations == []


# ---------------------------------------------------------------- oscillators


@pytest.mark.parametrize(
    ("chip_options", "clock", "sws"),
    [
        ({"hsi48_starts": False}, 48e6, 2),  # the PLL from HSI / 2 x 12
        ({"hsi48_starts": False, "pll_locks": False}, 8e6, 0),  # the HSI itself
    ],
)
def test_an_oscillator_that_never_starts_leaves_a_board_that_boots_and_talks(
    elf, chip_options, clock, sws
):
    sim = booted(elf, 0.4, chip=chip_options)
    chip = chip_of(sim)
    assert chip.sysclk == clock and (chip.register(RCC + 0x04) >> 2) & 3 == sws
    assert chip.violations == []
    statuses = [r for _, r in sim.reports]
    assert len(statuses) >= 4, "no STATUS: the board hangs"
    assert not sim.last_status().flags & StatusBits.SERVO_TIMEOUT  # the servos hear it
    assert chip.iwdg.kicks, "the watchdog never started"


# ---------------------------------------------------------------- the golden vectors


def test_the_golden_commands_get_their_answers_and_the_golden_move_its_sync_write(elf):
    sim = booted(elf)
    chip = chip_of(sim)
    sim.board.receive(VECTORS["ping"], sim.now)
    sim.run(0.01)
    assert sim.last_status().last_seq == 0xFFFF
    sim.board.receive(VECTORS["info request"], sim.now)
    sim.run(0.02)
    assert sim.last_info().version == FIRMWARE_VERSION
    frame_end = sim.now + len(VECTORS["arm command"]) * 10 / 115200
    chip.servo_log.clear()
    sim.board.receive(VECTORS["arm command"], sim.now)
    sim.run(0.05)
    cmd = GOLDEN_MESSAGES["arm command"]
    assert isinstance(cmd, ArmCommand)
    rows = [
        (ident, goal.to_bytes(2, "little") + speed.to_bytes(2, "little"))
        for ident, goal, speed in zip(
            CONFIG.servo_ids, cmd.goal_ticks, cmd.speed_units, strict=True
        )
    ]
    sync = encode_sync_write(Addr.GOAL_POSITION, rows)
    sent = [(t, data) for t, data in chip.servo_log if data == sync]
    assert sent, [d.hex() for _, d in chip.servo_log]
    delay = sent[0][0] - frame_end
    # the pass that decodes the frame takes tens of microseconds; a servo poll under way when the
    # frame ends (9.4 ms at most) is finished first
    assert 0 < delay < 0.0094 + 300e-6, delay
    assert sim.last_status().last_seq == cmd.seq
    assert [s.get(Addr.GOAL_POSITION, 2) for s in sim.board.servos] == list(cmd.goal_ticks)


# ---------------------------------------------------------------- a capture, a reset, the watchdog


def test_a_capture_grab_park_release(elf):
    sim = booted(elf)
    sim.send(ArmCommand(1, (600, 700, 300), (0, 0, 0), MagnetOp.GRAB))
    sim.run(3.0)
    assert sim.board.epm.holding and sim.last_status().magnet == MagnetReport.ON
    sim.send(ParkCommand(2))
    sim.run(2.5)
    assert all(
        abs(s.position - p) <= CONFIG.arrive_ticks
        for s, p in zip(sim.board.servos, PARK, strict=True)
    )
    sim.send(MagnetCommand(3, MagnetOp.RELEASE))
    sim.run(2.0)
    assert not sim.board.epm.holding and sim.last_status().magnet == MagnetReport.OFF
    assert sim.board.epm.ignored_s == 0.0
    assert chip_of(sim).violations == []


def test_a_reset_keeps_the_magnet_record_in_flash(elf):
    sim = booted(elf)
    sim.send(MagnetCommand(1, MagnetOp.GRAB))
    sim.run(1.5)
    assert sim.last_status().magnet == MagnetReport.ON
    sim.board.brownout(sim.now)
    sim.run(0.3)
    status = sim.last_status()
    assert status.magnet == MagnetReport.ON and status.boot_count == 2
    assert status.flags & StatusBits.BROWNOUT_RESET
    assert sim.board.flash.program_errors == 0 and sim.board.epm.holding


def test_the_watchdog_is_kicked_often_and_resets_a_board_stuck_on_its_servo_line(elf):
    sim = booted(elf, 2.0)
    chip = chip_of(sim)
    kicks = chip.iwdg.kicks
    gaps = [b - a for a, b in itertools.pairwise(kicks)]
    assert max(gaps) < CONFIG.watchdog_s
    assert chip.stack_used() < 1024 - 128  # the linker's stack, with a margin
    stuck_at = sim.now
    chip.usart[USART1].shift_free_at = float("inf")  # its transmitter never completes
    sim.run(1.0)
    fw = sim.board.firmware
    assert isinstance(fw, BinaryFirmware)
    assert [cause for _, cause in fw.resets] == ["watchdog"]
    assert 0.40 <= fw.resets[0][0] - stuck_at <= 0.5 + 0.03
    assert sim.last_status().flags & StatusBits.BROWNOUT_RESET  # not a power-on


def test_a_companion_byte_in_a_long_step_leaves_the_servo_polls_time_jumps(elf):
    """A late real-time loop steps the chip 50 ms at a time: a PING arriving in such a step,
    taken by the DMA only at its end, must not make the servo bus's polling loops run
    instruction by instruction (they did, 3.5x the instructions: the emulation fell behind the
    clock and the controller lost the board's STATUS)."""

    def instructions(ping: bool) -> int:
        sim = booted(elf)
        sim.dt = 0.05
        chip = chip_of(sim)
        before = chip.instructions
        if ping:
            sim.send(Ping())
        assert sim.statuses(0.2)
        return chip.instructions - before

    assert instructions(ping=True) < 1.2 * instructions(ping=False)


def test_a_starved_emulation_skips_to_the_clock_after_its_pass_and_the_board_goes_on(elf):
    """A real-time loop 2 s late (the emulation starved of CPU) does not execute the 2 s it lost
    (570,000 instructions at rest: it would only fall further behind): the chip ends its pass
    and skips to the clock, counted, with the watchdog held; the board then goes on talking and
    moving."""
    sim = booted(elf)
    chip = chip_of(sim)
    before = chip.instructions
    sim.board.advance(sim.now + 2.0, late_s=0.1)
    assert sim.board.counters.late_jumps == 1
    assert sim.board.counters.late_skipped_s == pytest.approx(2.0, abs=0.03)
    assert chip.instructions - before < 20_000  # one pass at most
    sim.now += 2.0
    sim.send(ArmCommand(1, (600, 700, 300), (0, 0, 0), MagnetOp.KEEP))
    assert sim.statuses(0.5)
    fw = sim.board.firmware
    assert isinstance(fw, BinaryFirmware) and fw.resets == [] and fw.chip is chip
    assert sim.last_status().last_seq == 1 and sim.board.servos[0].get(Addr.GOAL_POSITION, 2) == 600
    sim.board.advance(sim.now + 0.05, late_s=0.1)  # within the bound: every instruction runs
    assert sim.board.counters.late_jumps == 1 and chip.violations == []


def test_commands_arriving_during_servo_reads_cost_no_byte_of_their_answers(elf):
    """Companion bytes arriving while the firmware reads a servo put USART2 events between the
    servo answer's bytes: a clock read of the read loop must not wait on past an answer byte
    that came in the instructions before it (it did: the byte was overwritten, the READ re-sent
    after its 3 ms timeout, the command's SYNC_WRITE 3 ms later)."""
    sim = booted(elf)
    board, chip = sim.board, chip_of(sim)
    t = sim.now
    for k in range(60):  # 60 phases over 20 ms of the poll
        t += 0.05 + (k * 0.00733) % 0.02
        board.advance(t)
        board.receive(encode(ArmCommand(k + 1, (AWAY, PARK)[k % 2], (0, 0, 0))), t)
    board.advance(t + 0.05)
    assert chip.usart[USART1].lost == 0
    assert board.servos[0].get(Addr.GOAL_POSITION, 2) == (AWAY, PARK)[59 % 2][0]


# ---------------------------------------------------------------- clock error


@pytest.mark.parametrize("error", [-0.02, 0.02])
def test_the_board_still_talks_with_its_clock_2_per_cent_off(elf, error):
    sim = booted(elf, 0.4, clock_error=error)
    sim.send(InfoRequest())
    sim.run(0.05)
    assert not sim.last_status().flags & StatusBits.SERVO_TIMEOUT
    assert sim.last_info().version == FIRMWARE_VERSION


def test_a_clock_4_per_cent_off_is_where_it_stops(elf):
    """The servos read the board within 3 % of their own rate (ax12.hears), the UARTs each other
    within 3.33 % (RM0091 27.5.5): 4 % fast, the companion reads framing errors only and the
    servos hear nothing."""
    sim = booted(elf, 0.4, clock_error=0.04)
    chip = chip_of(sim)
    assert sim.reports == [] and chip.usart[USART2].lost > 0
    assert all(s.get(Addr.TORQUE_ENABLE) == 0 for s in sim.board.servos)
