"""Three vehicles on one network: each with its own controller and emulated board, all behind one
MAVProxy to one ground station. Each arm latches its own vehicle's system id, answers only
commands for its own system, and nothing of one system reaches another's arm."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink import mavutil

from payload_ctrl.tools.demo import free_udp_port
from tests.system.conftest import start_ready
from tests.system.harness import RunningSystem, wait_for

pytestmark = pytest.mark.slow

SYSIDS = (1, 2, 3)
MAV_TYPE_GRIPPER = 48
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_PAYLOAD_PARK = 47102


@pytest.fixture
def fleet(tmp_path: Path) -> Iterator[tuple[list[RunningSystem], int]]:
    mavproxy = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))
    assert mavproxy, "MAVProxy is installed by the Makefile's set-up (make test)"
    systems: list[RunningSystem] = []
    router = None
    try:
        for sysid in SYSIDS:
            system = start_ready(
                tmp_path / f"vehicle{sysid}", vehicle_flags=("--sysid", str(sysid))
            )
            systems.append(system)
            assert system.gcs is not None
            system.gcs.close()
        gcs_port = free_udp_port()
        masters = [f"--master=udpout:127.0.0.1:{s.gcs3_port}" for s in systems]
        router = subprocess.Popen(
            [
                sys.executable, mavproxy, *masters, f"--out=udpin:127.0.0.1:{gcs_port}",
                "--daemon", "--non-interactive", "--nowait", "--default-modules=",
                f"--state-basedir={tmp_path}",
            ],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path,
        )  # fmt: skip
        yield systems, gcs_port
    finally:
        if router is not None:
            router.kill()
            router.wait()
        for system in systems:
            print(system.diagnostics())
            system.close()


def test_each_arm_answers_only_its_own_system_behind_one_mavproxy(fleet):
    systems, gcs_port = fleet
    os.environ["MAVLINK20"] = "1"
    gcs = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{gcs_port}", source_system=255, source_component=190, dialect="common"
    )
    heard: dict[tuple[int, int], str] = {}
    acks: list[tuple[int, int, int, int, int]] = []
    next_beat = 0.0

    def pump() -> None:
        nonlocal next_beat
        if time.monotonic() >= next_beat:
            next_beat = time.monotonic() + 1.0
            gcs.mav.heartbeat_send(6, 8, 0, 0, 4)
        msg = gcs.recv_match(blocking=True, timeout=0.05)
        if msg is None:
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.get_type() == "HEARTBEAT":
            heard[src] = "arm" if msg.type == MAV_TYPE_GRIPPER else "vehicle"
        elif msg.get_type() == "COMMAND_ACK":
            acks.append((*src, msg.command, msg.target_system, msg.result))

    arms = {(s, 50) for s in SYSIDS}
    wait_for(
        "every vehicle and every arm heard through MAVProxy",
        lambda: (
            {k for k, v in heard.items() if v == "arm"} == arms
            and {k for k, v in heard.items() if v == "vehicle"} == {(s, 1) for s in SYSIDS}
        ),
        20.0,
        pump,
    )
    for sysid in SYSIDS:
        gcs.mav.command_long_send(sysid, 50, MAV_CMD_REQUEST_MESSAGE, 0, 0, 0, 0, 0, 0, 0, 0)
        gcs.mav.command_long_send(sysid, 50, MAV_CMD_PAYLOAD_PARK, 0, 0, 0, 0, 0, 0, 0, 0)
    end = time.monotonic() + 6.0
    while time.monotonic() < end:
        pump()
    request_acks = sorted(a[:2] for a in acks if a[2] == MAV_CMD_REQUEST_MESSAGE)
    assert request_acks == sorted(arms), f"one answer from each arm, got {acks}"
    parks = [a for a in acks if a[2] == MAV_CMD_PAYLOAD_PARK and a[4] != 5]
    assert sorted(a[:2] for a in parks) == sorted(arms)
    assert all(a[4] == 0 for a in parks), parks
    for sysid, system in zip(SYSIDS, systems, strict=True):  # started in this order
        system.check_alive()
        # each controller latched its own vehicle's system id (the answers above came from it);
        # from the starting id 1 to another one it says so
        if sysid != 1:
            assert f"system id latched to the autopilot's: {sysid}" in system.controller.stderr()
