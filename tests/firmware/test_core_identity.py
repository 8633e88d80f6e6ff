"""The compiled firmware core's INFO, LIMIT and bus scan on the emulated board: what it reports of
itself and its servos, that a limit moves nothing and is honoured, and that a servo set up with a
wrong id is found."""

from __future__ import annotations

import pytest

from mcu_emulator.ax12 import FIRMWARE_VERSION as SERVO_FIRMWARE
from mcu_emulator.ax12 import MODEL_NUMBER, Addr
from mcu_emulator.board import BoardModel
from mcu_emulator.firmware import FIRMWARE_VERSION, FirmwareConfig
from payload_ctrl.board.framing import encode_frame
from payload_ctrl.board.protocol import (
    NO_SERVO_ID,
    ArmCommand,
    InfoRequest,
    LimitCommand,
    ParkCommand,
    RefusalReason,
)
from payload_ctrl.board.reports import RefusalReport, ServoInfo
from tests.emulator.sim import SimCompanion

CONFIG = FirmwareConfig.for_arm()
PARK = CONFIG.park_ticks
SPEEDS = CONFIG.speed_limit_units


def parked(kind: str = "native") -> SimCompanion:
    sim = SimCompanion(BoardModel(start_ticks=PARK, firmware_kind=kind))  # type: ignore[arg-type]
    sim.run(0.1)
    return sim


def goals(sim: SimCompanion) -> list[int]:
    return [s.get(Addr.GOAL_POSITION, 2) for s in sim.board.servos]


@pytest.mark.parametrize("kind", ["native", "model"])
def test_info_names_the_firmware_and_each_servo_read_from_its_control_table(kind):
    sim = parked(kind)
    sim.send(InfoRequest())
    sim.run(0.02)
    info = sim.last_info()
    assert info.version == FIRMWARE_VERSION == (1, 3, 0)
    assert info.build_id == 0 and info.stray_id == NO_SERVO_ID
    assert info.servos == tuple(
        ServoInfo(k + 1, MODEL_NUMBER, SERVO_FIRMWARE, 1023, SPEEDS[k]) for k in range(3)
    )
    assert sim.last_status().last_seq == 0xFFFF  # a request, not a command


def test_info_reports_a_servo_of_another_model_as_it_reads_it():
    board = BoardModel(start_ticks=PARK)
    board.servos[2].table[Addr.MODEL_NUMBER : Addr.MODEL_NUMBER + 2] = (18).to_bytes(2, "little")
    sim = SimCompanion(board)
    sim.run(0.1)
    sim.send(InfoRequest())
    sim.run(0.02)
    assert [s.model for s in sim.last_info().servos] == [12, 12, 18]  # an AX-18A


def test_a_servo_with_a_wrong_id_is_found_by_the_bus_scan():
    sim = parked()
    sim.board.servos[1].table[Addr.ID] = 4  # set up as id 4, not 2
    sim.run(0.6)  # ids 0 and 4 (1..3 skipped): the second scan PING, 80 ms apart
    sim.send(InfoRequest())
    sim.run(0.05)  # a poll with a silent servo keeps the bus (and the main loop) 20 ms
    info = sim.last_info()
    assert info.stray_id == 4 and info.servos[1].servo_id == 2
    assert sim.last_status().servos[1].position_ticks == 0xFFFF
    sim.board.servos[1].table[Addr.ID] = 2  # put right: every servo answers, no stray id
    sim.run(0.1)
    sim.send(InfoRequest())
    sim.run(0.05)
    assert sim.last_info().stray_id == NO_SERVO_ID


def test_a_limit_moves_nothing_writes_torque_limit_and_is_taken():
    sim = parked()
    before = goals(sim), [round(s.position) for s in sim.board.servos], sim.board.epm.pulse_us
    sim.send(LimitCommand(4, (409, 205, 0), (9, 9, 0)))
    sim.run(0.1)
    assert (goals(sim), [round(s.position) for s in sim.board.servos], sim.board.epm.pulse_us) == (
        before
    )
    assert [s.get(Addr.TORQUE_LIMIT, 2) for s in sim.board.servos] == [409, 205, 1023]
    assert sim.last_status().last_seq == 4 and sim.refusals() == []
    sim.send(InfoRequest())
    sim.run(0.02)
    caps = [(s.torque_limit, s.speed_limit) for s in sim.last_info().servos]
    assert caps == [(409, 9), (205, 9), (1023, SPEEDS[2])]


def test_the_speed_cap_bounds_later_moves_and_the_park():
    sim = parked()
    sim.send(LimitCommand(1, (0, 0, 0), (9, 9, 9)))
    sim.run(0.05)
    sim.send(ArmCommand(2, (600, 700, 300), (0, 50, 1023)))  # 0 = the limit, and above the cap
    sim.run(0.05)
    assert [s.get(Addr.MOVING_SPEED, 2) for s in sim.board.servos] == [9, 9, 9]
    sim.send(ParkCommand(3))
    sim.run(0.05)
    assert [s.get(Addr.MOVING_SPEED, 2) for s in sim.board.servos] == [9, 9, 9]
    sim.send(LimitCommand(4, (0, 0, 0), (0, 0, 0)))  # back to the board's own limits
    sim.send(ArmCommand(5, (600, 700, 300), (0, 0, 0)))
    sim.run(0.05)
    assert tuple(s.get(Addr.MOVING_SPEED, 2) for s in sim.board.servos) == SPEEDS


def test_a_torque_limit_caps_the_load_a_blocked_servo_reports():
    sim = parked()
    sim.board.servos[1].stalled = True
    sim.send(LimitCommand(1, (0, 409, 0), (0, 0, 0)))
    sim.send(ArmCommand(2, (PARK[0], 700, PARK[2]), (0, 0, 0)))
    sim.run(0.2)
    assert abs(sim.last_status().servos[1].load) == 409


def test_a_limit_out_of_range_is_refused_and_changes_nothing():
    sim = parked()
    payload = LimitCommand.STRUCT.pack(6, 409, 100, 0, 9, 9, 9)  # 100: below the 205 floor
    sim.board.receive(encode_frame(0xA5, payload), sim.now)
    sim.run(0.05)
    assert sim.refusals() == [RefusalReport(6, RefusalReason.BAD_VALUE, 0xA5)]
    assert [s.get(Addr.TORQUE_LIMIT, 2) for s in sim.board.servos] == [1023, 1023, 1023]
    assert sim.last_status().last_seq == 0xFFFF


def test_a_limit_is_refused_busy_while_a_servo_reports_errors():
    sim = parked()
    sim.board.servos[2].overload = True  # its Shutdown drops Torque Limit to 0
    sim.run(0.05)
    sim.send(LimitCommand(7, (409, 409, 409), (0, 0, 0)))
    sim.run(0.05)
    assert sim.refusals() == [RefusalReport(7, RefusalReason.BUSY, 3)]
    assert sim.board.servos[2].get(Addr.TORQUE_LIMIT, 2) == 0  # still shut down: not driven again


@pytest.mark.parametrize("kind", ["native", "model"])
def test_a_reset_does_not_drive_a_servo_its_shutdown_stopped(kind):
    """The servos keep their 12 V through a board reset: the set-up after it must not rewrite the
    Torque Limit the servo's alarm Shutdown set to 0 (the boot park would then drive it)."""
    sim = parked(kind)
    sim.board.servos[2].overload = True
    sim.run(0.05)
    sim.board.servos[2].overload = False  # the load is off: the Shutdown stays until power-off
    sim.run(0.05)
    assert sim.board.servos[2].get(Addr.TORQUE_LIMIT, 2) == 0
    sim.board.brownout(sim.now)
    sim.run(0.5)
    assert sim.board.servos[2].get(Addr.TORQUE_LIMIT, 2) == 0, "a reset drove it again"
    assert [s.get(Addr.TORQUE_LIMIT, 2) for s in sim.board.servos[:2]] == [1023, 1023]
    assert tuple(s.get(Addr.MOVING_SPEED, 2) for s in sim.board.servos) == SPEEDS


def test_a_reset_forgets_the_limits_and_sets_full_torque_again():
    sim = parked()
    sim.send(LimitCommand(1, (409, 409, 409), (9, 9, 9)))
    sim.run(0.05)
    sim.board.brownout(sim.now)
    sim.run(0.1)
    assert [s.get(Addr.TORQUE_LIMIT, 2) for s in sim.board.servos] == [1023, 1023, 1023]
    assert tuple(s.get(Addr.MOVING_SPEED, 2) for s in sim.board.servos) == SPEEDS


def test_a_limit_re_sent_with_the_last_seq_changes_nothing():
    sim = parked()
    sim.send(LimitCommand(1, (409, 409, 409), (9, 9, 9)))
    sim.run(0.05)
    sim.send(LimitCommand(1, (0, 0, 0), (0, 0, 0)))
    sim.run(0.05)
    assert [s.get(Addr.TORQUE_LIMIT, 2) for s in sim.board.servos] == [409, 409, 409]
    assert sim.board.firmware.counters.resent == 1
