"""The real process behind MAVProxy (a real external router) with the emulated board on a pty.

ground station (pymavlink, common dialect) <-UDP-> mavproxy.py <-UDP-> payload-ctrl run <-pty->
emulated board. Every user-facing function a ground station uses must work through it.
"""

import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from mcu_emulator.runner import EmulatedBoard
from payload_ctrl.app.logread import read_messages
from payload_ctrl.tools.demo import free_udp_port, stop_process
from sitl_scripts.ground_station import (
    FRAME_BODY_FRD,
    GRIPPER_GRAB,
    GRIPPER_RELEASE,
    MAGNET_KEEP,
    MAV_CMD_DO_GRIPPER,
    MAV_CMD_PAYLOAD_CONTROL,
    MAV_CMD_PAYLOAD_MOVE,
    MAV_CMD_PAYLOAD_PARK,
    GroundStation,
)

ACCEPTED, DENIED = 0, 2


@pytest.fixture
def system(tmp_path: Path) -> Iterator[tuple[GroundStation, Path]]:
    mavproxy = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))
    assert mavproxy, "MAVProxy is installed by the Makefile's set-up (make test)"
    board = EmulatedBoard().start()
    to_router, to_gcs = free_udp_port(), free_udp_port()
    stem = tmp_path / "run"
    controller = subprocess.Popen(
        [
            sys.executable, "-m", "payload_ctrl.cli", "run",
            "--mavlink", f"udpout:127.0.0.1:{to_router}",
            "--board", board.path, "--log", str(stem),
        ],
        stderr=subprocess.PIPE,
    )  # fmt: skip
    router = subprocess.Popen(
        [
            sys.executable, mavproxy,
            f"--master=udpin:127.0.0.1:{to_router}",
            f"--out=udpin:127.0.0.1:{to_gcs}",
            "--daemon", "--non-interactive", "--nowait", "--default-modules=",
            f"--state-basedir={tmp_path}",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=tmp_path,
    )  # fmt: skip
    try:
        gcs = GroundStation(f"udpout:127.0.0.1:{to_gcs}")
        yield gcs, stem
    finally:
        stop_process(router)
        stop_process(controller)
        board.stop()


@pytest.mark.slow
def test_a_ground_station_drives_the_arm_through_mavproxy(system):
    gcs, stem = system
    gcs.wait_for_arm(timeout_s=20.0)
    gcs.wait_for_state("PARKED", timeout_s=20.0)
    assert gcs.command("take control", MAV_CMD_PAYLOAD_CONTROL, (1.0,)) == ACCEPTED
    target = (FRAME_BODY_FRD, MAGNET_KEEP, 0, 0, 0.08, 0.02, 0.24)
    assert gcs.command("move", MAV_CMD_PAYLOAD_MOVE, target) == ACCEPTED
    assert gcs.command("grab", MAV_CMD_DO_GRIPPER, (0.0, GRIPPER_GRAB)) == ACCEPTED
    gcs.pump(0.6)
    assert gcs.magnet_state == "ON"
    assert gcs.joints is not None
    far = (FRAME_BODY_FRD, MAGNET_KEEP, 0, 0, 0.5, 0.0, 0.0)
    assert gcs.command("out of reach", MAV_CMD_PAYLOAD_MOVE, far) == DENIED
    assert gcs.command("park", MAV_CMD_PAYLOAD_PARK, ()) == ACCEPTED
    assert gcs.command("release", MAV_CMD_DO_GRIPPER, (0.0, GRIPPER_RELEASE)) == ACCEPTED
    gcs.pump(0.6)
    assert gcs.magnet_state == "OFF"
    # parameters through the router too
    assert gcs.target is not None
    gcs.link.mav.param_request_read_send(*gcs.target, b"TILT_MAX_DEG", -1)
    end = time.monotonic() + 5
    values: list[Any] = []
    while not values and time.monotonic() < end:
        values = [m for m in gcs.pump(0.1) if m.get_type() == "PARAM_VALUE"]
    assert values and values[0].param_id == "TILT_MAX_DEG"
    assert values[0].param_value == pytest.approx(30.0)
    # the recording holds every command the ground station sent, as it arrived
    gcs.pump(0.8)  # past the recording's flush interval
    recorded = [
        r.fields["command"]
        for r in read_messages(stem.with_suffix(".tlog"))
        if r.name == "COMMAND_LONG" and (r.sysid, r.compid) == (255, 190)
    ]
    sent = [e.detail["name"] for e in gcs.timeline if e.what == "command"]
    assert len(sent) == 6
    assert len(recorded) >= len(sent)  # retries, if any, are recorded too
    assert set(recorded) == {
        MAV_CMD_PAYLOAD_CONTROL,
        MAV_CMD_PAYLOAD_MOVE,
        MAV_CMD_DO_GRIPPER,
        MAV_CMD_PAYLOAD_PARK,
    }
