"""Replays of recordings made by the real processes where a companion computer lives: a loaded
machine, a controller stopped (SIGSTOP) and killed (SIGKILL) and started again on the same
recording, its wall clock stepped back an hour. Each replays decision for decision (format 2:
goals compared exactly)."""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from sitl_scripts.ground_station import (
    FRAME_BODY_FRD,
    MAV_CMD_PAYLOAD_CONTROL,
    MAV_CMD_PAYLOAD_MOVE,
    capture,
)
from tests.system.conftest import MakeSystem, start_ready
from tests.system.harness import ARM_COMPID, RunningSystem, wait_for
from tests.system.loaded import record_loaded_capture, replay_recorded
from tests.system.test_faults import ST, in_control, move

pytestmark = pytest.mark.slow

ACCEPTED = 0


def test_a_capture_recorded_under_load_replays_exactly(tmp_path: Path):
    """Before: the demo's capture recorded while two busy loops shared the cores replayed with
    differences (3 runs of 3), e.g. ARM_COMMAND seq 1 goals [555, 707, 642] recorded against
    [553, 707, 642]: the loop's late passes were not in the recording, the replay woke on
    time. ``bench/bench_replay_load.py`` runs this ten times."""
    result, inexact = replay_recorded(record_loaded_capture(tmp_path / "loaded"))
    assert result.same and inexact == 0, (result.first_divergence, result.notes)
    assert result.board["matched"] == result.board["recorded"] > 0
    assert result.answers["matched"] == result.answers["recorded"] >= 7
    assert result.seen["runs"] == 1 and result.seen["format_1_runs"] == 0


def test_stalls_and_a_restart_of_the_controller_replay_exactly(make_system: MakeSystem):
    """SIGSTOP 1 s while idle and 1 s mid-move, then SIGKILL and a restart on the same
    recording and one more move: before, the replay ticked through the stalls ("board status
    lost") and took the two runs for one (the second's seqs as re-sends)."""
    system, gcs, obs = in_control(make_system)
    proc = system.controller.proc
    assert proc is not None

    def stopped(seconds: float) -> None:
        proc.send_signal(signal.SIGSTOP)
        try:
            gcs.pump(seconds)  # the world goes on (pumped: a full socket loses)
        finally:
            proc.send_signal(signal.SIGCONT)

    def moved(xyz: tuple[float, float, float], stall_s: float = 0.0) -> None:
        before = len(gcs.received)
        target = move(FRAME_BODY_FRD, xyz)
        gcs.link.mav.command_long_send(1, ARM_COMPID, MAV_CMD_PAYLOAD_MOVE, 0, *target, 0.0)
        if stall_s:
            obs.wait_status("the arm MOVING", lambda s: s.arm_state == ST["MOVING"], 3.0)
            stopped(stall_s)

        def answered() -> object:
            ack = gcs.ack(MAV_CMD_PAYLOAD_MOVE)
            return ack is not None and gcs.received_since(before, ack) and ack

        ack = wait_for("the move's final ACK", answered, 8.0, lambda: gcs.pump(0.05))
        assert ack.result == ACCEPTED, ack

    stopped(1.0)
    moved((0.05, 0.0, 0.25), stall_s=1.0)
    system.restart_controller(signal.SIGKILL)
    obs.wait_status("the new run ready", lambda s: s.arm_state in (ST["PARKED"], ST["IDLE"]), 30.0)
    assert gcs.run("control", MAV_CMD_PAYLOAD_CONTROL, (1.0,)).result == ACCEPTED
    moved((0.0, 0.1, 0.2))
    time.sleep(0.3)
    assert system.controller.stop() == 0
    result, inexact = replay_recorded(system.stem)
    assert result.same and inexact == 0, (result.first_divergence, result.notes)
    assert result.seen["runs"] == 2 and result.seen["cut_short"] == 1, result.runs
    assert result.seen["stalls"] >= 2, result.runs
    assert result.board["matched"] == result.board["recorded"] >= 2


class SteppedWallClockSystem(RunningSystem):
    """The system with a controller whose wall clock steps back an hour 6 s after it starts
    (``tests.app.wall_stepped_run``: ``payload-ctrl run``'s process, as NTP or a GPS fix
    would step it; the monotonic clock goes on)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.controller.args = [
            sys.executable, "-m", "tests.app.wall_stepped_run",
            str(self.folder / "payload-ctrl.toml"), str(self.board_path), str(self.stem),
            "6.0", f"udpin:127.0.0.1:{self.companion_port}",
        ]  # fmt: skip


def test_a_capture_across_a_wall_clock_step_back_replays_exactly(tmp_path: Path):
    """Before: the records took the step, and the replay refused the flight's own .board as
    "foreign" (the span taken as first..last record)."""
    system = start_ready(tmp_path / "stepped", kind=SteppedWallClockSystem)
    try:
        assert system.gcs is not None
        assert capture(system.gcs, (0.10, 0.0, 0.28)), system.diagnostics()
        assert "wall clock stepped -3600.0" in system.controller.stderr(), system.diagnostics()
    finally:
        system.close()
    result, inexact = replay_recorded(system.stem)
    assert result.same and inexact == 0, (result.first_divergence, result.notes)
    assert result.seen["wall_steps"] == 1
    assert result.board["matched"] == result.board["recorded"] > 0
