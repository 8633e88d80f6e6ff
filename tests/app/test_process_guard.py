"""An unexpected exception while handling one input is caught, counted and logged; the loop and
the arm go on. A request the core could not take moves nothing and is answered FAILED (not left
running); once the core has taken it, a fault further down (the recording, say) neither costs
the other outputs nor turns the answer into a failure: the real outcome is reported."""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path
from typing import Any

import pytest

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.board.framing import encode
from tests.app.parked import arrived_status, park_status, parked_process


def test_a_failing_step_is_counted_and_the_next_request_is_served(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
):
    with parked_process(tmp_path) as parked:
        core = parked.process.core
        real_step = core.step
        failures = [RuntimeError("injected fault")]

        def failing_once(now: float, event: Any) -> Any:
            if failures and type(event).__name__ == "MoveRequest":
                raise failures.pop()
            return real_step(now, event)

        core.step = failing_once  # type: ignore[method-assign]
        with caplog.at_level(logging.ERROR, logger="payload_ctrl"):
            parked.send_move(0.05, 0.0, 0.25)
            assert parked.step_until(lambda: parked.process.internal_errors == 1)
        assert not failures
        assert any(
            "internal error" in r.getMessage() and r.exc_info is not None for r in caplog.records
        )
        parked.step_until(lambda: False, timeout_s=0.1)
        assert parked.arm_commands() == []  # the failed input moved nothing
        answers = [
            (m.command, m.result) for m in parked.received() if m.get_type() == "COMMAND_ACK"
        ]
        assert (47100, dialect.MAV_RESULT_FAILED) in answers
        parked.send_move(0.10, 0.0, 0.23)
        assert parked.step_until(lambda: bool(parked.arm_commands()))
        assert parked.process.internal_errors == 1


def _failing_once(real: Any, fault: Exception) -> Any:
    """``real`` with ``fault`` raised by its first call."""
    faults = [fault]

    def call(*args: Any) -> Any:
        if faults:
            raise faults.pop()
        return real(*args)

    return call


def _acks(parked: Any) -> list[tuple[int, int]]:
    return [(m.command, m.result) for m in parked.received() if m.get_type() == "COMMAND_ACK"]


def _move_with_a_recording_fault(parked: Any, method: str) -> list[tuple[int, int]]:
    """Send a move with the recorder's ``method`` failing once (a full disk); the frame goes out
    and the fault is counted. Returns the answers so far."""
    recorder = parked.process.recorder
    assert recorder is not None
    no_space = OSError(28, "No space left on device")
    setattr(recorder, method, _failing_once(getattr(recorder, method), no_space))
    parked.send_move(0.05, 0.0, 0.25)
    assert parked.step_until(lambda: bool(parked.arm_commands()))
    assert parked.process.internal_errors == 1
    return _acks(parked)


def test_a_fault_after_the_frame_still_reports_the_real_outcome(tmp_path: Path):
    with parked_process(tmp_path) as parked:
        acks = _move_with_a_recording_fault(parked, "board")
        assert (47100, dialect.MAV_RESULT_IN_PROGRESS) in acks  # the other outputs went on
        (command,) = parked.arm_commands()
        os.write(parked.master, arrived_status(command))
        done: list[tuple[int, int]] = []

        def answered() -> bool:
            done.extend(_acks(parked))
            return (47100, dialect.MAV_RESULT_ACCEPTED) in done

        assert parked.step_until(answered)
        assert (47100, dialect.MAV_RESULT_FAILED) not in acks + done
        parked.step_until(lambda: False, timeout_s=0.1)
        assert parked.arm_commands() == [command]  # written once: never again by the link
        assert parked.process.unrecorded_board_bytes == len(encode(command))


def test_a_failing_recording_of_the_input_costs_no_answer(tmp_path: Path):
    with parked_process(tmp_path) as parked:
        acks = _move_with_a_recording_fault(parked, "mavlink")
        assert (47100, dialect.MAV_RESULT_IN_PROGRESS) in acks


def test_a_failing_recording_of_the_boards_bytes_costs_neither_the_status_nor_the_loop(
    tmp_path: Path,
):
    with parked_process(tmp_path) as parked:
        recorder = parked.process.recorder
        assert recorder is not None
        recorder.board = _failing_once(  # type: ignore[method-assign]
            recorder.board, OSError(28, "No space left on device")
        )
        parked.step_until(lambda: False, timeout_s=0.3)  # the board goes quiet
        os.write(parked.master, park_status())
        time.sleep(0.02)
        parked.process.step(time.monotonic())  # the link's poll is not guarded: must not raise
        assert parked.process.unrecorded_board_bytes > 0
        assert parked.process.core.status(time.monotonic()).board_age_s < 0.1  # STATUS fed
