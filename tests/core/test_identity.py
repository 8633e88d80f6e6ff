"""The board's identity (INFO) in the core: said at connect, and it fails closed: nothing moves
until an INFO confirms the arm's servos (at the first connection, after a reset, after a silent
servo answers again); servos that are not the arm's (a wrong id or order, another model) are a
fault; a board without INFO runs only when the configuration allows it."""

from __future__ import annotations

import math

from payload_ctrl.board.convert import report_event
from payload_ctrl.board.protocol import MsgId, RefusalReason
from payload_ctrl.board.reports import RefusalReport
from payload_ctrl.core.controller import Controller
from payload_ctrl.core.events import ArmState, BoardIdentity, Refusal, RequestState, TargetFrame
from payload_ctrl.core.identity import identity_fault
from payload_ctrl.core.settings import ControllerSettings
from payload_ctrl.kinematics import default_arm
from tests.core.helpers import PARK, Run, status
from tests.core.test_controller import move, started
from tests.settings import controller_settings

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


OLD_FIRMWARE = report_event(
    RefusalReport(0xFFFF, RefusalReason.UNKNOWN_ID, MsgId.INFO_REQUEST), default_arm()
)
"""A firmware older than 1.1.0 refusing INFO_REQUEST: the identity it cannot report."""


def first_status_then(*events: object, settings: ControllerSettings | None = None) -> Run:
    """The board's first STATUS, then ``events`` (no INFO but those given)."""
    run = Run(Controller(settings)) if settings is not None else Run()
    run.send(status())
    for event in events:
        run.send(event)  # type: ignore[arg-type]
    return run


def refused_and_nothing_sent(run: Run, rid: int, refusal: Refusal = Refusal.BOARD_FAULT) -> bool:
    run.send(move(rid))
    run.tick()
    return run.updates(rid)[-1].refusal is refusal and run.commands() == []


def moves_once_confirmed(run: Run, rid: int) -> bool:
    """The board's INFO confirms the arm's servos; then a move ``rid`` is taken."""
    run.send(GOOD)
    run.send(move(rid))
    run.tick()
    return run.last_state(rid) is RequestState.IN_PROGRESS


def test_the_refusal_of_an_older_firmware_is_no_identity():
    assert BoardIdentity(firmware=None) == OLD_FIRMWARE


def test_an_older_firmware_without_info_moves_nothing_unless_the_configuration_allows_it():
    run = first_status_then(OLD_FIRMWARE)
    assert any("firmware reports no version (older than 1.1.0" in t for t in run.texts())
    assert any("board.allow_firmware_without_info = true runs it" in t for t in run.texts())
    assert run.ctl.arm_state is ArmState.FAULT
    assert refused_and_nothing_sent(run, 1)
    allowed = controller_settings(allow_firmware_without_info=True)
    run = first_status_then(OLD_FIRMWARE, settings=allowed)
    assert run.ctl.arm_state is ArmState.PARKED
    assert not any("board fault" in t for t in run.texts())
    run.send(move(1))
    run.tick()
    assert run.last_state(1) is RequestState.IN_PROGRESS
    assert run.commands()


def test_nothing_moves_while_every_info_is_lost():
    run = first_status_then()
    for k in range(40):  # 2 s of STATUS and no INFO
        run.send(status(), 0.05)
        run.send(move(k + 1))
        run.tick()
        assert run.updates(k + 1)[-1].refusal is Refusal.BUSY
    assert run.commands() == []
    assert run.ctl.arm_state is ArmState.BOOTING
    assert not any("board fault" in t for t in run.texts()), "waiting for the INFO is no fault"


def test_a_refusal_of_info_after_an_info_is_a_fault_until_the_next_info():
    run = Run().booted()
    run.send(BoardIdentity((1, 1, 0), 0, (1, 2, 3), (12, 18, 12)))  # an AX-18A fitted
    assert run.ctl.arm_state is ArmState.FAULT
    run.send(OLD_FIRMWARE)  # a forged or confused refusal must not clear it
    assert run.ctl.arm_state is ArmState.FAULT
    assert any("refused INFO_REQUEST after it reported an INFO" in t for t in run.texts())
    assert refused_and_nothing_sent(run, 1)
    run = Run().booted()
    run.send(OLD_FIRMWARE)
    assert run.ctl.arm_state is ArmState.FAULT, "after a good INFO too"
    assert refused_and_nothing_sent(run, 1)
    assert moves_once_confirmed(run, 2)


def test_an_info_without_the_model_of_a_servo_that_answers_confirms_nothing():
    run = first_status_then(BoardIdentity((1, 1, 0), 0, (1, 2, 3), (12, 0, 12)))
    assert run.ctl.arm_state is ArmState.FAULT
    assert any("servo 2 answers but the board's INFO has no model" in t for t in run.texts())
    assert refused_and_nothing_sent(run, 1)
    run.send(GOOD)
    assert run.ctl.arm_state is ArmState.PARKED


def test_joints_swapped_on_the_bus_are_a_fault():
    # the same three ids, driven in another order: joint 1's goal would go to servo 2
    assert identity_fault(BoardIdentity((1, 1, 0), 0, (2, 1, 3), (12, 12, 12)), (1, 2, 3))
    run = first_status_then(BoardIdentity((1, 1, 0), 0, (2, 1, 3), (12, 12, 12)))
    assert run.ctl.arm_state is ArmState.FAULT
    assert refused_and_nothing_sent(run, 1)


def test_an_unchanged_info_again_says_nothing_new():
    run = Run().booted()
    before = len(run.texts())
    for _ in range(20):
        run.send(GOOD, 0.05)
    assert len(run.texts()) == before


def test_a_board_reset_needs_a_new_info_before_anything_moves():
    run = Run().booted()
    run.send(status(boot=2), 0.05)
    assert refused_and_nothing_sent(run, 1)
    assert moves_once_confirmed(run, 2)


def test_a_servo_back_from_silence_refuses_a_move_until_the_info():
    run = Run().booted()
    run.send(status((PARK[0], math.nan, PARK[2])), 0.05)
    run.send(status(), 0.05)  # it answers again: maybe another servo
    assert refused_and_nothing_sent(run, 1)
    assert any("servo 2 answers again" in t for t in run.texts())
    assert moves_once_confirmed(run, 2)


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
