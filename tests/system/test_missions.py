"""Capture missions over the real processes: the flying vehicle (both autopilot flavours), the
controller, the emulated board and the vision source, the mission uploaded by pymavlink, MAVSDK
(MissionRaw, in-process) or MAVProxy's ``wp load``, and started by the capture script or MAVSDK."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.system.conftest import MakeSystem
from tests.system.harness import RunningSystem

pytestmark = pytest.mark.slow

OBJECT = (4.0, 1.5)
DROP = (0.0, 4.0)


def mission_system(make_system: MakeSystem, autopilot: str, drift: str = "0,0,0") -> RunningSystem:
    system = make_system(
        vehicle_flags=("--autopilot", autopilot, "--start", "ground", "--sway-deg", "0"),
        vision_flags=("--object", f"{OBJECT[0]},{OBJECT[1]},0", "--drift", drift),
    )
    assert system.gcs is not None
    system.gcs.close()  # the capture's client takes over the ground-station link
    return system


def capture(
    system: RunningSystem, autopilot: str, url: str, *flags: str, timeout_s: float = 90.0
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [
            sys.executable, "-m", "sitl_scripts.capture_mission", "--link", url,
            "--autopilot", autopilot, "--object", f"{OBJECT[0]},{OBJECT[1]}",
            "--drop", f"{DROP[0]},{DROP[1]}", "--timeout", str(timeout_s), *flags,
        ],
        check=False, capture_output=True, text=True, timeout=timeout_s + 30,
    )  # fmt: skip


def assert_captured(result: subprocess.CompletedProcess[str], system: RunningSystem) -> None:
    assert result.returncode == 0, f"{result.stdout}\n{result.stderr}\n{system.diagnostics()}"
    system.check_alive()


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_a_capture_mission_uploaded_by_pymavlink(make_system: MakeSystem, autopilot: str):
    system = mission_system(make_system, autopilot)
    result = capture(system, autopilot, f"udpout:127.0.0.1:{system.gcs_port}")
    assert_captured(result, system)
    print(result.stdout)
