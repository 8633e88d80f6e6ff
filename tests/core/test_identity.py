"""The board's identity (INFO) in the core: said at connect, and servos that are not the arm's
(a wrong id, another model) are a fault that refuses motion; a board without INFO works on."""

from __future__ import annotations

import math

from payload_ctrl.board.convert import report_event
from payload_ctrl.board.protocol import MsgId, RefusalReason, RefusalReport
from payload_ctrl.core.events import ArmState, BoardIdentity, Refusal, RequestState, TargetFrame
from payload_ctrl.core.identity import identity_fault
from payload_ctrl.kinematics import default_arm
from tests.core.helpers import Run, status
from tests.core.test_controller import move, started

GOOD = BoardIdentity((1, 1, 0), 0x8A4210E0, (1, 2, 3), (12, 12, 12))


def test_the_firmware_and_the_servo_ids_are_said_at_connect():
    run = Run().booted()
    run.send(GOOD)
    assert "board firmware 1.1.0 (build 8a4210e0); servo ids 1, 2, 3" in run.texts()
    assert run.ctl.arm_state is ArmState.PARKED


def test_a_board_driving_other_ids_than_the_configuration_is_a_fault_and_nothing_moves():
    run = Run().booted()
    run.send(BoardIdentity((1, 1, 0), 0, (1, 2, 4), (12, 12, 12)))
    assert "board fault: the board drives servo ids [1, 2, 4], the configuration has [1, 2, 3]" in (
        run.texts()
    )
    assert run.ctl.arm_state is ArmState.FAULT
    run.send(move())
    assert run.last_state(1) is RequestState.REFUSED
    assert run.updates(1)[-1].refusal is Refusal.BOARD_FAULT
    assert run.commands() == []


def test_a_servo_of_another_model_is_a_fault_and_a_running_move_fails():
    run = Run().booted()
    run.send(move())
    run.tick()
    assert run.commands()
    run.send(BoardIdentity((1, 1, 0), 0, (1, 2, 3), (12, 18, 12)))
    assert run.last_state(1) is RequestState.FAILED
    assert any("servo 2 is model 18, not an AX-12A (12)" in t for t in run.texts())


def test_a_servo_not_read_yet_is_no_identity_fault():
    assert identity_fault(BoardIdentity((1, 1, 0), 0, (1, 2, 3), (12, 0, 12)), (1, 2, 3)) == ""


def test_an_older_firmware_refusing_info_works_on_without_identity():
    refusal = RefusalReport(0xFFFF, RefusalReason.UNKNOWN_ID, MsgId.INFO_REQUEST)
    event = report_event(refusal, default_arm())
    assert event == BoardIdentity(firmware=None)
    run = Run().booted()
    run.send(event)
    assert any("firmware reports no version (older than 1.1.0" in t for t in run.texts())
    assert not any("refused" in t for t in run.texts())
    run.send(status())
    assert run.ctl.arm_state is ArmState.PARKED


def hold_through_a_silent_servo(run: Run) -> int:
    """A level hold runs; servo 2 falls silent, then answers again (no INFO yet): the commands'
    count before it answered."""
    run.send(GOOD)
    run.level_flight()
    cmd = started(run, frame=TargetFrame.LEVEL, target=(0.08, 0.0, 0.24), hold=True)
    run.send(status(cmd.joints_rad), 0.5)
    q = cmd.joints_rad
    run.send(status((q[0], math.nan, q[2])))
    for k in range(30):
        run.attitude(roll=math.radians(5 * math.sin(k / 10)))
    n = len(run.commands())
    run.send(status(q))
    for k in range(50):  # 0.5 s of a swaying vehicle: the hold would re-solve every sample
        run.attitude(roll=math.radians(5 * math.sin(k / 10)))
    return n


def test_a_servo_back_from_silence_moves_nothing_until_the_boards_info_confirms_it():
    run = Run().booted()
    n = hold_through_a_silent_servo(run)
    assert run.commands()[n:] == [], "it may be another servo: no goal before the INFO"
    assert any("servo 2 answers again" in t for t in run.texts())
    run.send(BoardIdentity((1, 1, 0), 0x8A4210E0, (1, 2, 3), (12, 29, 12)))  # an MX-28
    for _ in range(50):
        run.attitude()
    assert run.commands()[n:] == []
    assert any("servo 2 is model 29" in t for t in run.texts())


def test_the_boards_info_confirming_the_servo_lets_the_hold_go_on():
    run = Run().booted()
    n = hold_through_a_silent_servo(run)
    run.send(GOOD)
    for _ in range(50):
        run.attitude(roll=0.05)
    assert run.commands()[n:], "the same servo: the hold resumes"
