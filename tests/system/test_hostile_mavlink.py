"""Hostile MAVLink over the real system: signed replays across a restart, and what is counted.

The controller runs with a signing key (signing not required: the simulated vehicle does not
sign); a signed ground station talks to its UDP port directly.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

from payload_ctrl.board.protocol import ArmCommand
from tests.mavlink.gcs import Gcs
from tests.system.conftest import MakeSystem
from tests.system.harness import CONFIG_TOML, RunningSystem, wait_for

pytestmark = pytest.mark.slow

KEY = bytes(range(7, 39))
MOVE, PARK = 47100, 47102
ACCEPTED, IN_PROGRESS = 0, 5
PARKED, IDLE = 1, 2
BODY_FRD = 12


def signed_system(make_system: MakeSystem, folder: Path) -> RunningSystem:
    key = folder / "mavlink.key"
    key.write_text(KEY.hex() + "\n")
    return make_system(config_toml=f'{CONFIG_TOML}\n[mavlink]\nsigning_key_file = "{key}"\n')


def final_result(gcs: Gcs, command: int) -> int:
    return int(gcs.acks(command, timeout=8.0)[-1].result)


@pytest.mark.parametrize("stop", [signal.SIGKILL, signal.SIGTERM], ids=["killed", "stopped"])
def test_a_signed_move_captured_before_a_restart_is_refused_after_it(
    make_system: MakeSystem, tmp_path: Path, stop: int
):
    system = signed_system(make_system, tmp_path)
    obs = system.observer()
    gcs = Gcs(system.companion_port, sysid=240, key=KEY)
    try:
        gcs.heartbeat()
        captured = gcs.command_long(MOVE, (BODY_FRD, 0, 0, 0, 0.05, 0.0, 0.25))
        assert final_result(gcs, MOVE) == ACCEPTED
        gcs.command_long(PARK)
        assert final_result(gcs, PARK) == ACCEPTED

        system.restart_controller(stop)
        restarted = time.time()
        obs.wait_status("the new controller PARKED", lambda s: s.arm_state == PARKED, 10.0)
        gcs.send_raw(captured)
        assert [a.result for a in gcs.acks(MOVE, until_final=False, timeout=1.5)] == []
        counted = obs.wait_status("the replay counted", lambda s: s.link_drop_count >= 1, 3.0)
        assert counted.arm_state == PARKED
        arm_frames = [
            m
            for m in system.commands_sent_between(restarted, time.time())
            if isinstance(m, ArmCommand)
        ]
        assert arm_frames == []
        wait_for(
            "the replay in the log",
            lambda: "1 replayed" in system.controller.stderr(),
            7.0,
            lambda: obs.pump(0.1),
        )

        # the same ground station, taking over the controller's timestamp, is obeyed at once
        gcs.poll(0.5)
        gcs.command_long(MOVE, (BODY_FRD, 0, 0, 0, 0.05, 0.0, 0.25))
        assert final_result(gcs, MOVE) == ACCEPTED
        system.check_alive()
    finally:
        gcs.close()
