"""The emulated firmware, servos and magnet in simulated time (fast, exact)."""

from __future__ import annotations

import pytest

from mcu_emulator.ax12 import Addr
from mcu_emulator.board import BoardModel
from mcu_emulator.dynamixel import ErrorBit
from mcu_emulator.faults import LineFaults
from mcu_emulator.firmware import FirmwareConfig
from payload_ctrl.board.framing import encode
from payload_ctrl.board.protocol import (
    NO_POSITION,
    ArmCommand,
    MagnetCommand,
    MagnetOp,
    MagnetReport,
    ParkCommand,
    Ping,
    RefusalReason,
    StatusBits,
)
from payload_ctrl.board.reports import RefusalReport, StatusReport
from payload_ctrl.core.events import NO_SEQ
from tests.emulator.sim import SimCompanion

CONFIG = FirmwareConfig.for_arm()
PARK = CONFIG.park_ticks
BAND = CONFIG.arrive_ticks
"""Ticks from its goal a servo loaded by the arm's weight settles within (its compliance band)."""


def near(ticks, goals) -> bool:
    return all(abs(t - g) <= BAND for t, g in zip(ticks, goals, strict=True))


def parked() -> SimCompanion:
    sim = SimCompanion(BoardModel(start_ticks=PARK))
    sim.run(0.1)
    assert not sim.last_status().flags & StatusBits.PARKING
    return sim


def test_boot_sets_the_speed_limits_torque_angle_limits_and_parks():
    sim = SimCompanion(BoardModel())
    first = sim.statuses(0.06)[0][1]
    assert first.flags & StatusBits.PARKING and first.boot_count == 1
    assert first.last_seq == NO_SEQ
    servos = sim.board.servos
    assert [s.get(Addr.MOVING_SPEED, 2) for s in servos] == [90, 135, 135]
    assert [s.get(Addr.TORQUE_ENABLE) for s in servos] == [1, 1, 1]
    assert [(s.get(Addr.CW_ANGLE_LIMIT, 2), s.get(Addr.CCW_ANGLE_LIMIT, 2)) for s in servos] == [
        (0, 1023),
        (512, 853),
        (171, 853),
    ]
    sim.run(1.2)  # J2/J3: 307 ticks (90 degrees) at 15 RPM = 1.0 s
    last = sim.last_status()
    assert near([s.position_ticks for s in last.servos], PARK)
    assert not last.flags & StatusBits.PARKING
    assert last.moving == (False, False, False)


def test_arm_command_during_the_boot_park_is_refused_busy():
    sim = SimCompanion(BoardModel())
    sim.run(0.05)
    sim.send(ArmCommand(3, PARK, (0, 0, 0)))
    sim.run(0.05)
    assert sim.refusals() == [RefusalReport(3, RefusalReason.BUSY)]


def test_joint_speeds_are_the_thesis_speeds_and_clamped_to_the_limit():
    sim = parked()
    # J1 0 -> 90 degrees at 10 RPM (asked 1023 units: clamped to 90), J2 90 -> 0 at 15 RPM
    sim.send(ArmCommand(1, (PARK[0] + 307, 512, PARK[2]), (1023, 0, 0)))
    t0 = sim.now
    arrival = {}
    for t, st in sim.statuses(2.0):
        for i in (0, 1):
            if i not in arrival and not st.moving[i] and st.last_seq == 1:
                arrival[i] = t - t0
    assert sim.board.servos[0].get(Addr.MOVING_SPEED, 2) == 90
    assert arrival[0] == pytest.approx(1.5, abs=0.06)
    assert arrival[1] == pytest.approx(1.0, abs=0.06)


def test_out_of_limit_command_is_refused_and_nothing_moves_or_magnetises():
    sim = parked()
    before = [s.position for s in sim.board.servos]
    sim.send(ArmCommand(5, (PARK[0], 900, PARK[2]), (0, 0, 0), MagnetOp.GRAB))
    sim.run(0.5)
    assert RefusalReport(5, RefusalReason.OUTSIDE_LIMITS, 2) in sim.refusals()
    assert [s.position for s in sim.board.servos] == before
    assert [s.get(Addr.GOAL_POSITION, 2) for s in sim.board.servos] == list(PARK)
    last = sim.last_status()
    assert last.flags & StatusBits.LIMIT_REFUSED and last.last_seq == NO_SEQ
    assert sim.board.epm.state == MagnetReport.OFF
    sim.send(ParkCommand(6))
    sim.run(0.05)
    assert not sim.last_status().flags & StatusBits.LIMIT_REFUSED


def test_magnet_takes_about_a_second_and_a_reset_never_releases_it():
    sim = parked()
    sim.send(MagnetCommand(1, MagnetOp.GRAB))
    seen = [(t, st.magnet) for t, st in sim.statuses(1.3)]
    on_at = next(t for t, m in seen if m == MagnetReport.ON) - seen[0][0]
    assert seen[0][1] == MagnetReport.MAGNETISING
    assert on_at == pytest.approx(1.0, abs=0.06)
    assert sim.board.epm.holding
    sim.board.brownout(sim.now)
    after = sim.statuses(0.1)[-1][1]
    assert after.boot_count == 2 and after.flags & StatusBits.BROWNOUT_RESET
    assert after.magnet == MagnetReport.ON
    assert sim.board.epm.holding


def test_reset_during_a_magnet_change_reports_unknown_until_a_change_ends():
    sim = parked()
    sim.send(MagnetCommand(1, MagnetOp.GRAB))
    sim.run(0.3)
    sim.board.brownout(sim.now)
    assert sim.statuses(0.1)[-1][1].magnet == MagnetReport.UNKNOWN
    sim.run(1.0)
    assert sim.last_status().magnet == MagnetReport.UNKNOWN  # the board has no evidence
    assert sim.board.epm.holding  # the magnet's own controller finished the change
    sim.send(MagnetCommand(2, MagnetOp.GRAB))
    sim.run(1.1)
    assert sim.last_status().magnet == MagnetReport.ON


def test_release_is_the_only_way_off_and_a_reversal_mid_change_is_busy():
    sim = parked()
    sim.send(MagnetCommand(1, MagnetOp.GRAB))
    sim.run(0.2)
    sim.send(MagnetCommand(2, MagnetOp.RELEASE))
    sim.run(0.05)
    assert RefusalReport(2, RefusalReason.BUSY) in sim.refusals()
    sim.run(1.0)
    sim.send(ArmCommand(3, PARK, (0, 0, 0), MagnetOp.KEEP))
    sim.send(ParkCommand(4))
    sim.run(0.2)
    assert sim.board.epm.holding
    sim.send(MagnetCommand(5, MagnetOp.RELEASE))
    states = [st.magnet for _, st in sim.statuses(1.6)]
    assert states[0] == MagnetReport.DEMAGNETISING and states[-1] == MagnetReport.OFF
    assert not sim.board.epm.holding
    assert sim.board.epm.pulse_us == 1500.0  # back to neutral once the change is done


def test_silent_servo_is_reported_and_set_up_again_when_it_answers():
    sim = parked()
    sim.board.servos[1].silent = True
    sim.run(0.1)
    last = sim.last_status()
    assert last.flags & StatusBits.SERVO_TIMEOUT
    assert last.servos[1].position_ticks == NO_POSITION
    assert last.servos[0].position_ticks == PARK[0]
    sim.board.servos[1].silent = False
    sim.board.servos[1].table[Addr.TORQUE_ENABLE] = 0  # it lost power meanwhile
    sim.run(0.1)
    last = sim.last_status()
    assert not last.flags & StatusBits.SERVO_TIMEOUT
    assert near([last.servos[1].position_ticks], [PARK[1]])
    assert sim.board.servos[1].get(Addr.TORQUE_ENABLE) == 1
    assert sim.board.firmware.counters.servo_timeouts == 1


def test_stalled_and_overloaded_servos_show_in_the_status():
    sim = parked()
    sim.board.servos[0].stalled = True
    sim.board.servos[2].overload = True
    held = round(sim.board.servos[2].position)
    sim.send(ArmCommand(1, (PARK[0] + 100, PARK[1], PARK[2] + 50), (0, 0, 0)))
    sim.run(1.0)
    last = sim.last_status()
    assert last.servos[0].position_ticks == PARK[0] and last.moving[0]
    assert last.servos[0].load == 1023
    assert last.servos[2].error & ErrorBit.OVERLOAD
    assert last.servos[2].position_ticks == held  # shut down: Torque Limit 0, no drive
    assert sim.board.servos[2].get(Addr.TORQUE_LIMIT, 2) == 0
    assert last.flags & StatusBits.SERVO_ERROR


def test_board_answers_damaged_commands_with_refusals():
    sim = parked()
    bad_checksum = bytearray(encode(ParkCommand(7)))
    bad_checksum[-1] ^= 0xFF
    sim.board.receive(bytes(bad_checksum), sim.now)
    bad_length = b"\x62\x04\xa1\x08\x00\x00"
    sim.board.receive(bad_length + bytes((sum(bad_length) & 0xFF,)), sim.now)
    sim.run(0.1)
    assert sim.refusals() == [
        RefusalReport(NO_SEQ, RefusalReason.BAD_CHECKSUM),
        RefusalReport(8, RefusalReason.BAD_LENGTH, 0xA1),
    ]
    assert sim.last_status().rx_errors == 2


def test_status_rate_and_ping():
    sim = parked()
    n = len(sim.statuses(1.0))
    assert 19 <= n <= 21
    sim.send(Ping())
    t0 = sim.now
    first = sim.statuses(0.02)
    assert first and first[0][0] - t0 < 0.01  # 4 + 32 bytes at 115200 = 3.1 ms


def test_bytes_leave_no_faster_than_the_baud():
    board = BoardModel(config=FirmwareConfig.for_arm(status_hz=5000.0), start_ticks=PARK)
    sim = SimCompanion(board, dt=0.001)
    sim.run(0.2)
    before = sim.decoder.counters.frames
    sim.run(1.0)
    frames = sim.decoder.counters.frames - before
    wire_limit = 115200 / (32 * 10)
    assert 0.97 * wire_limit <= frames <= wire_limit + 1


def test_line_faults_are_seen_by_the_companion_decoder_and_counted_by_the_board():
    board = BoardModel(start_ticks=PARK, tx_faults=LineFaults(corrupt_rate=0.01, seed=3))
    sim = SimCompanion(board)
    statuses = sim.statuses(2.0)
    assert board.tx_faults.corrupted > 0
    assert sim.decoder.counters.dropped > 0
    assert 20 <= len(statuses) < 40  # 0.99 ** 32: about 72 % of 40 frames arrive whole
    assert all(isinstance(r, StatusReport) for _, r in statuses)


def test_a_late_loop_that_advances_gets_what_an_on_time_board_sends():
    def frames(step_s: float, advance: bool) -> int:
        board = BoardModel(config=FirmwareConfig.for_arm(status_hz=1000.0), start_ticks=PARK)
        sim = SimCompanion(board)
        now = 0.0
        sim.decoder.feed(board.step(now))  # power on at 0 in both cases
        while now < 1.0:
            now += step_s
            out = board.advance(now) if advance else board.step(now)
            sim.decoder.feed(out)
        return sim.decoder.counters.frames

    on_time = frames(0.0005, advance=False)
    # the wire limit at 115200 is 360 STATUS frames a second; the 50 Hz servo poll blocks the
    # loop about 8 ms in every 20, while the 128-byte ring drains, so the board sends fewer
    assert on_time >= 320
    assert frames(0.05, advance=True) >= on_time - 2
    assert frames(0.05, advance=False) < on_time - 100  # without catching up the wire idles


def holding() -> SimCompanion:
    sim = parked()
    sim.send(MagnetCommand(1, MagnetOp.GRAB))
    sim.run(1.1)
    assert sim.last_status().magnet == MagnetReport.ON
    return sim


FAR = (PARK[0] + 150, PARK[1], PARK[2])  # 44 degrees of J1: 0.73 s at 10 RPM


def test_a_move_with_release_releases_only_after_arrival():
    sim = holding()
    sim.send(ArmCommand(2, FAR, (0, 0, 0), MagnetOp.RELEASE))
    during = sim.statuses(0.6)
    assert all(st.magnet == MagnetReport.ON for _, st in during)
    assert all(st.flags & StatusBits.MAGNET_PENDING for _, st in during)
    assert sim.board.epm.holding
    after = [st for _, st in sim.statuses(2.0)]
    assert after[-1].magnet == MagnetReport.OFF
    assert not after[-1].flags & StatusBits.MAGNET_PENDING
    first_change = next(st for st in after if st.magnet == MagnetReport.DEMAGNETISING)
    assert first_change.servos[0].position_ticks == FAR[0] and not any(first_change.moving)


def test_a_new_motion_cancels_a_pending_release():
    sim = holding()
    sim.send(ArmCommand(2, FAR, (0, 0, 0), MagnetOp.RELEASE))
    sim.run(0.3)
    sim.send(ArmCommand(3, PARK, (0, 0, 0), MagnetOp.KEEP))
    sim.run(2.0)
    assert sim.last_status().magnet == MagnetReport.ON
    assert sim.board.epm.holding


@pytest.mark.parametrize("fault", ["brownout", "stalled"])
def test_a_pending_release_never_happens_after_a_reset_or_without_arrival(fault):
    sim = holding()
    if fault == "stalled":
        sim.board.servos[0].stalled = True
    sim.send(ArmCommand(2, FAR, (0, 0, 0), MagnetOp.RELEASE))
    sim.run(0.3)
    if fault == "brownout":
        sim.board.brownout(sim.now)
    sim.run(2.5)
    assert sim.board.epm.holding
    assert sim.last_status().magnet == MagnetReport.ON


def test_a_board_held_in_reset_sends_nothing_drops_what_it_gets_and_boots_when_let_go():
    board = BoardModel(start_ticks=(512, 819, 205))
    sim = SimCompanion(board)
    sim.run(0.2)
    board.hold_in_reset(True, sim.now)
    sim.send(Ping())
    quiet = sim.run(0.2)
    assert quiet == [] and board.counters.rx_lost_in_reset == len(encode(Ping()))
    assert board.next_deadline() == float("inf")  # nothing to do: a runner would sleep
    board.hold_in_reset(False, sim.now)
    statuses = sim.statuses(0.2)
    assert statuses and statuses[-1][1].boot_count == 2
