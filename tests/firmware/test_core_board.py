"""The compiled firmware core on the emulated board: the re-send rule, the boot sequence on the
servo bus, bus retries and status return level, the EPM pulse, the flash record, the watchdog."""

from __future__ import annotations

from dataclasses import dataclass, field

from mcu_emulator.ax12 import Addr, baud_of
from mcu_emulator.board import BoardModel
from mcu_emulator.bus import Answer, BusPort, wire_time_s
from mcu_emulator.dynamixel import BROADCAST_ID, Instruction, Packet, PacketDecoder
from mcu_emulator.firmware import FirmwareConfig
from mcu_emulator.flash import SLOT_BYTES, SLOTS
from mcu_emulator.native import NativeFirmware
from payload_ctrl.board.framing import encode
from payload_ctrl.board.protocol import (
    ArmCommand,
    MagnetCommand,
    MagnetOp,
    MagnetReport,
    ParkCommand,
    RefusalReason,
    StatusBits,
)
from payload_ctrl.board.reports import RefusalReport
from tests.emulator.sim import SimCompanion

CONFIG = FirmwareConfig.for_arm()
PARK = CONFIG.park_ticks
AWAY = (600, 700, 300)
SYNC_WRITE_BYTES = 23  # three rows of Goal Position + Moving Speed
SERVO_BPS = baud_of(16)


def parked() -> SimCompanion:
    sim = SimCompanion(BoardModel(start_ticks=PARK))
    sim.run(0.1)
    assert isinstance(sim.board.firmware, NativeFirmware)
    return sim


def goals(sim: SimCompanion) -> list[int]:
    return [s.get(Addr.GOAL_POSITION, 2) for s in sim.board.servos]


# ---------------------------------------------------------------- the re-send rule


def test_a_command_with_the_last_seq_is_answered_with_a_status_and_nothing_else():
    sim = parked()
    sim.send(ArmCommand(5, AWAY, (0, 0, 0)))
    sim.run(0.05)
    assert goals(sim) == list(AWAY) and sim.last_status().last_seq == 5
    sent = sim.board.firmware.counters.statuses_sent
    # the same seq again, whatever it carries: no goal write, no magnet action, no refusal
    sim.send(ArmCommand(5, PARK, (0, 0, 0), MagnetOp.GRAB))
    sim.send(ParkCommand(5))
    sim.send(MagnetCommand(5, MagnetOp.GRAB))
    sim.run(0.03)  # less than a periodic status period, more than a poll (11 ms of bus)
    counters = sim.board.firmware.counters
    assert counters.resent == 3 and counters.statuses_sent >= sent + 3
    assert goals(sim) == list(AWAY)
    assert sim.board.epm.pulse_us == CONFIG.epm_neutral_us
    assert sim.refusals() == []
    assert sim.last_status().last_seq == 5


def test_a_refused_command_is_not_taken_so_its_seq_is_no_re_send():
    sim = parked()
    sim.send(ArmCommand(7, (PARK[0], 900, PARK[2]), (0, 0, 0)))  # J2 outside: refused
    sim.run(0.05)
    sim.send(ArmCommand(7, AWAY, (0, 0, 0)))
    sim.run(0.05)
    assert sim.refusals() == [RefusalReport(7, RefusalReason.OUTSIDE_LIMITS, 2)]
    assert goals(sim) == list(AWAY) and sim.last_status().last_seq == 7
    assert sim.board.firmware.counters.resent == 0


def test_after_a_reset_no_seq_is_a_re_send():
    sim = parked()
    sim.send(ParkCommand(3))
    sim.run(0.05)
    sim.board.brownout(sim.now)
    sim.run(1.5)
    sim.send(ArmCommand(3, AWAY, (0, 0, 0)))
    sim.run(0.05)
    assert goals(sim) == list(AWAY) and sim.last_status().last_seq == 3


# ---------------------------------------------------------------- the magnet


def test_a_grab_pulse_is_held_half_a_second_then_neutral_and_on_is_reported_after_a_second():
    sim = parked()
    sim.send(MagnetCommand(1, MagnetOp.GRAB))
    sim.run(0.45)
    assert sim.board.epm.pulse_us == CONFIG.epm_on_us
    assert sim.last_status().magnet == MagnetReport.MAGNETISING
    sim.run(0.1)
    assert sim.board.epm.pulse_us == CONFIG.epm_neutral_us
    sim.run(0.5)
    assert sim.last_status().magnet == MagnetReport.ON
    assert sim.board.flash.magnet == MagnetReport.ON and not sim.board.flash.magnet_changing


# ---------------------------------------------------------------- the servo bus


@dataclass
class RecordingPort(BusPort):
    """A bus master that keeps every instruction packet it sends."""

    packets: list[Packet] = field(default_factory=list)
    _reader: PacketDecoder = field(default_factory=PacketDecoder)

    def transfer(self, data: bytes, now: float, expect: int = 0, timeout_s: float = 0.0) -> bytes:
        self.packets += self._reader.feed(data)
        return super().transfer(data, now, expect, timeout_s)


def booted_with_recorder(board: BoardModel) -> RecordingPort:
    port = RecordingPort(board.bus, board.bus.baud_bps)
    board.firmware_bus = port
    board.firmware = NativeFirmware(board.config, port, board.epm.set_pulse_width, board.flash)
    board.step(0.0)
    return port


def test_boot_reads_each_servo_sets_speed_limit_and_torque_then_parks_with_one_sync_write():
    board = BoardModel()
    port = booted_with_recorder(board)
    first = [(p.ident, p.code, p.params[:1]) for p in port.packets[:6]]
    assert first == [
        (1, Instruction.READ, bytes((Addr.MODEL_NUMBER,))),  # model .. status return level
        (1, Instruction.READ, bytes((Addr.TORQUE_LIMIT,))),  # 0: shut down, left so
        (1, Instruction.WRITE, bytes((Addr.MOVING_SPEED,))),  # servo 1's limits already match
        (1, Instruction.WRITE, bytes((Addr.TORQUE_ENABLE,))),
        (2, Instruction.READ, bytes((Addr.MODEL_NUMBER,))),  # servo 2 set up next, its own
        (2, Instruction.WRITE, bytes((Addr.CW_ANGLE_LIMIT,))),  # limits differ: written
    ]
    # every set-up before the poll's first reading: none comes between two readings
    reads = [(p.ident, p.params[:1]) for p in port.packets if p.code == Instruction.READ]
    poll = [(1, bytes((Addr.TORQUE_ENABLE,))), (2, bytes((Addr.TORQUE_LIMIT,)))]
    poll += [(3, bytes((Addr.TORQUE_LIMIT,)))]
    at = reads.index(poll[0])
    assert reads[at : at + 3] == poll
    assert {ident for ident, first in reads[:at] if first == bytes((Addr.MODEL_NUMBER,))} == {
        1,
        2,
        3,
    }
    assert port.packets[0].params == bytes((Addr.MODEL_NUMBER, Addr.STATUS_RETURN_LEVEL + 1))
    # Moving Speed = the speed limit and Torque Limit = full, in one WRITE of RAM 32..35
    assert port.packets[2].params == bytes((Addr.MOVING_SPEED, 90, 0, 0xFF, 0x03))
    sync = [p for p in port.packets if p.ident == BROADCAST_ID]
    assert len(sync) == 1 and sync[0].code == Instruction.SYNC_WRITE
    assert sync[0].params[:2] == bytes((Addr.GOAL_POSITION, 4))
    assert [s.get(Addr.GOAL_POSITION, 2) for s in board.servos] == list(PARK)


def test_an_unanswered_instruction_is_sent_once_more():
    board = BoardModel()
    board.servos[1].silent = True
    port = booted_with_recorder(board)
    port.packets.clear()
    start = board.firmware_bus.free_at
    board.advance(start + 1.0)
    to_2 = [p for p in port.packets if p.ident == 2]
    # each poll: the set-up READ, unanswered, then a PING (answered at any Status Return
    # Level), unanswered too; no poll READ after them (it would time out too), so the poll
    # keeps its 20 ms period
    once = [(Instruction.READ, Addr.MODEL_NUMBER), (Instruction.PING, None)]
    seen = [(p.code, p.params[0] if p.params else None) for p in to_2]
    assert seen and seen == once * (len(seen) // 2)
    assert len(seen) // 2 >= 50, "a poll every 20 ms"
    assert board.firmware.counters.servo_timeouts == 0  # it never answered, so none is new


def test_a_servo_that_answers_only_reads_is_set_to_status_return_level_2():
    board = BoardModel()
    board.servos[2].table[Addr.STATUS_RETURN_LEVEL] = 1
    booted_with_recorder(board)
    assert board.servos[2].get(Addr.STATUS_RETURN_LEVEL) == 2
    assert board.servos[2].get(Addr.TORQUE_ENABLE) == 1


@dataclass
class SyncWriteTimes(BusPort):
    """A bus master that notes when each SYNC_WRITE's last byte reached the servos (s)."""

    ends: list[float] = field(default_factory=list)

    def exchange(self, data: bytes, now: float, expect: int = 0, timeout_s: float = 0.0) -> Answer:
        answer = super().exchange(data, now, expect, timeout_s)
        if data[2] == BROADCAST_ID and data[4] == Instruction.SYNC_WRITE:
            self.ends.append(answer.end)
        return answer


def test_a_command_waits_for_one_servo_read_of_the_poll_not_for_the_whole_poll():
    """The periodic poll reads one servo a main-loop pass, and the loop takes the companion's
    bytes between two reads: at any phase of the poll an ARM_COMMAND's SYNC_WRITE starts at most
    one read (the longest, Torque Enable .. Moving: 8 + 29 bytes and the 0.5 ms return delay,
    3.6 ms of bus) after the frame's last byte, not the whole poll (9.4 ms) after it."""
    board = BoardModel(start_ticks=PARK)
    port = SyncWriteTimes(board.bus, board.bus.baud_bps)
    board.firmware_bus = port
    board.firmware = NativeFirmware(board.config, port, board.epm.set_pulse_width, board.flash)
    board.step(0.0)
    t = 0.5
    board.advance(t)
    waits = []
    for k in range(40):  # 20.0 .. 39.5 ms after the last: every phase of the 20 ms poll
        t += 0.020 + k * 0.0005
        frame = encode(ArmCommand(k + 1, (AWAY, PARK)[k % 2], (0, 0, 0)))
        board.advance(t)
        board.receive(frame, t)
        n = len(port.ends)
        board.advance(t + 0.015)
        assert len(port.ends) == n + 1
        arrived = t + wire_time_s(len(frame), board.baud_bps)
        waits.append(port.ends[-1] - arrived - wire_time_s(SYNC_WRITE_BYTES, SERVO_BPS))
    assert min(waits) >= 0.0
    longest_read = wire_time_s(8 + 29, SERVO_BPS) + 500e-6
    assert max(waits) <= longest_read + 1e-5
    assert sum(w > 1e-3 for w in waits) >= 10  # some landed in a read: the phases were spread


# ---------------------------------------------------------------- flash and watchdog


def test_the_record_wears_the_page_evenly_and_survives_each_erase():
    sim = parked()
    for _ in range(SLOTS + 10):
        sim.board.brownout(sim.now)
    assert sim.board.flash.boot_count == SLOTS + 11
    assert sim.board.flash.erases == 1 and sim.board.flash.program_errors == 0
    sim.run(0.08)  # the set-up of three servos, the park and a poll: 50 ms of bus
    assert sim.last_status().boot_count == SLOTS + 11


def test_a_record_cut_short_by_a_reset_is_skipped():
    sim = parked()
    flash = sim.board.flash
    base = next(s for s in range(SLOTS) if flash.read16(s * SLOT_BYTES) == 0xFFFF) * SLOT_BYTES
    for k, word in enumerate((99, 0x0002, 99 ^ 0x0002 ^ 0xA5A5)):  # no commit word: cut short
        flash.program16(base + 2 * k, word)
    sim.board.brownout(sim.now)
    assert flash.boot_count == 2  # counted on from the last whole record (1), not from 99
    assert flash.program_errors == 0


def test_the_watchdog_is_kicked_only_while_the_main_loop_polls():
    sim = parked()
    fw = sim.board.firmware
    assert isinstance(fw, NativeFirmware)
    assert fw.watchdog_ok()
    assert fw.watchdog_ok(sim.now + 0.2)
    assert not fw.watchdog_ok(sim.now + 0.3)  # the loop stuck for 300 ms: let the IWDG reset


def test_parking_flag_clears_once_the_servos_stop():
    sim = SimCompanion(BoardModel())
    sim.run(0.1)
    assert sim.last_status().flags & StatusBits.PARKING
    sim.run(1.2)
    assert not sim.last_status().flags & StatusBits.PARKING
