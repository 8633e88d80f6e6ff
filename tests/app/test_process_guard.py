"""An unexpected exception while handling one input is caught, counted and logged; the loop and
the arm go on: nothing is sent for the failed input, its command is answered FAILED (not left
running), and the next request is served."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import pytest

from mavlink_defs.generated import payload_ctrl as dialect
from tests.app.parked import parked_process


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
