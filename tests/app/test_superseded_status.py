"""Of the STATUSes read together the core gets the latest, but never loses a fault the board
reported in an earlier one."""

from __future__ import annotations

import os
import time
from pathlib import Path

from payload_ctrl.board.framing import encode
from payload_ctrl.board.protocol import ArmCommand, MagnetReport, StatusBits
from payload_ctrl.board.reports import ServoReport, StatusReport
from payload_ctrl.core.events import Refusal
from tests.app.parked import arrived_status, parked_process

OVERLOAD = 0x20


def moving_status(command: ArmCommand, error: int = 0) -> bytes:
    """The board took ``command`` and moves; servo 2 reports ``error`` bits."""
    flags = StatusBits.SERVO_ERROR if error else StatusBits.NONE
    servos = (ServoReport(512), ServoReport(700, error=error), ServoReport(300))
    report = StatusReport(
        command.seq, 1, flags, MagnetReport.OFF, (True, True, True), 120, 0, servos
    )
    return encode(report)


def test_a_servo_fault_in_a_superseded_status_still_fails_the_move(tmp_path: Path):
    with parked_process(tmp_path) as parked:
        parked.send_move(0.05, 0.0, 0.25)
        assert parked.step_until(lambda: bool(parked.arm_commands()))
        command = parked.arm_commands()[-1]
        core = parked.process.core
        assert core.status(time.monotonic()).active_request != -1
        # one read holds an overload report and, after it, a clean one (a loop gap, a burst)
        os.write(parked.master, moving_status(command, OVERLOAD) + moving_status(command))
        time.sleep(0.02)
        parked.process.step(time.monotonic())
        state = core.status(time.monotonic())
        assert state.active_request == -1  # the move FAILED on the board's fault
        assert state.refusals[Refusal.BOARD_FAULT] == 1


def test_after_a_long_gap_the_core_gets_the_latest_status_not_one_from_inside_the_gap(
    tmp_path: Path,
):
    # the loop stalled 10 s: 7 s of STATUS wait (more than one 4 KB read), the arm arrived at
    # the end; the move is done, not judged late on a STATUS from the middle of the gap
    with parked_process(tmp_path) as parked:
        parked.send_move(0.05, 0.0, 0.25)
        assert parked.step_until(lambda: bool(parked.arm_commands()))
        command = parked.arm_commands()[-1]
        gap = moving_status(command) * 136 + arrived_status(command) * 4
        assert len(gap) > 4096
        os.write(parked.master, gap)
        time.sleep(0.05)
        parked.process.step(time.monotonic() + 10.0)
        state = parked.process.core.status(time.monotonic() + 10.0)
        assert state.active_request == -1
        assert state.refusals[Refusal.TIMEOUT] == 0  # done, not timed out
