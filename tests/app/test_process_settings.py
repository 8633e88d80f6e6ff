"""Settings on the running process: a calibration change never moves a joint.

The arm, region and mount change only while the arm is at rest with nothing running; then the
status re-reads the joints as the board holds them, under the new calibration, and nothing is
sent to the board.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import pytest

from payload_ctrl.kinematics.arm import TICK_RAD
from tests.app.parked import Parked, arrived_status, parked_process


def _values(messages: list[Any], name: str) -> list[float]:
    return [m.param_value for m in messages if m.get_type() == "PARAM_VALUE" and m.param_id == name]


def _texts(messages: list[Any]) -> list[str]:
    return [m.text for m in messages if m.get_type() == "STATUSTEXT"]


def _set(parked: Parked, name: str, value: float) -> list[Any]:
    """PARAM_SET, then step until its PARAM_VALUE came; every message received meanwhile."""
    parked.param_set(name, value)
    got: list[Any] = []

    def answered() -> bool:
        got.extend(parked.received())
        return bool(_values(got, name))

    assert parked.step_until(answered)
    return got


def test_a_zero_tick_change_is_refused_while_a_move_runs_and_moves_nothing_at_rest(
    tmp_path: Path,
):
    config = tmp_path / "payload-ctrl.toml"
    config.write_text("[arm.j1]\nzero_tick = 512.0\n", encoding="utf-8")
    with parked_process(tmp_path, config) as parked:
        process = parked.process
        parked.send_move(0.10, 0.0, 0.23)
        assert parked.step_until(lambda: bool(parked.arm_commands()))
        (command,) = parked.arm_commands()
        got = _set(parked, "ARM_J1_ZERO_TICK", 612.0)
        assert _values(got, "ARM_J1_ZERO_TICK") == [512.0]  # refused: the value kept
        assert "ARM_J1_ZERO_TICK: not at rest: request 1 running" in _texts(got)
        assert process.config.arm.j1.zero_tick == 512.0
        assert "zero_tick = 512.0" in config.read_text(encoding="utf-8")
        # the board arrives; the request ends; now the change is taken and moves nothing
        os.write(parked.master, arrived_status(command))
        assert parked.step_until(lambda: process.core.arm_state.name == "IDLE")
        before = process.core.status(0.0)
        got = _set(parked, "ARM_J1_ZERO_TICK", 612.0)
        assert _values(got, "ARM_J1_ZERO_TICK") == [612.0]
        assert "zero_tick = 612.0" in config.read_text(encoding="utf-8")
        after = process.core.status(0.0)
        step = 100 * TICK_RAD  # about 29 degrees
        assert after.measured_q[0] == pytest.approx(before.measured_q[0] - step)
        assert after.goal_q[0] == pytest.approx(before.goal_q[0] - step)
        # the board keeps reporting the same ticks: they read the new way, and nothing is sent
        for _ in range(5):
            os.write(parked.master, arrived_status(command))
            parked.step_until(lambda: False, timeout_s=0.05)
        assert parked.arm_commands() == [command]
        assert abs(process.core.status(0.0).measured_q[0] - after.measured_q[0]) < 1e-9


@pytest.mark.parametrize("with_file", [False, True])
def test_the_log_says_what_changed_and_whether_it_was_saved(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, with_file: bool
):
    config = tmp_path / "payload-ctrl.toml" if with_file else None
    if config is not None:
        config.write_text("[control]\ntilt_limit_deg = 30.0\n", encoding="utf-8")
    with (
        caplog.at_level(logging.INFO, logger="payload_ctrl"),
        parked_process(tmp_path, config) as parked,
    ):
        _set(parked, "TILT_MAX_DEG", 20.0)
        _set(parked, "HB_RATE_HZ", 2.0)
    lines = [r.getMessage() for r in caplog.records if "parameter change" in r.getMessage()]
    where = f"saved to {config}" if config else "not saved (no --config file): lasts until exit"
    assert lines == [
        f"parameter change control.tilt_limit_deg 30.0 -> 20.0; {where}",
        f"parameter change mavlink.heartbeat_hz 1.0 -> 2.0 (acts at the next start); {where}",
    ]
