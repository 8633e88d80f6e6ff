"""Capture missions over the real processes: the flying vehicle (both autopilot flavours), the
controller, the emulated board and the vision source, the mission uploaded by pymavlink, MAVSDK
(MissionRaw, in-process) or MAVProxy's ``wp load``, and started by the capture script or MAVSDK."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sitl_scripts.autopilot import FLAVOURS
from sitl_scripts.mission_plan import capture_plan, wpl_text
from tests.system.conftest import MakeSystem
from tests.system.harness import RunningSystem, wait_for

pytestmark = pytest.mark.slow

OBJECT = (4.0, 1.5)
DROP = (0.0, 4.0)


def mission_system(make_system: MakeSystem, autopilot: str, drift: str = "0,0,0") -> RunningSystem:
    system = make_system(
        vehicle_flags=(
            "--autopilot",
            autopilot,
            "--start",
            "ground",
            "--sway-deg",
            "0",
            "--gust",
            "0.3",
        ),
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


@pytest.mark.parametrize(
    ("autopilot", "drift"), [("px4", "0,0,0"), ("ardupilot", "0.004,0.002,0")], ids=["px4", "drift"]
)
def test_a_capture_mission_uploaded_by_pymavlink(make_system: MakeSystem, autopilot, drift):
    """The surface capture; on ArduPilot the drifting-object variant (the arm intercepts)."""
    system = mission_system(make_system, autopilot, drift)
    result = capture(system, autopilot, f"udpout:127.0.0.1:{system.gcs_port}")
    assert_captured(result, system)
    assert "capture mission: capture done" in result.stderr


def pause() -> None:
    time.sleep(0.1)


def watcher(system: RunningSystem, autopilot: str, *flags: str) -> subprocess.Popen[str]:
    """The capture script on the first ground-station link, leaving the upload to another
    client; it has heard the vehicle and the arm before this returns."""
    proc = subprocess.Popen(
        [
            sys.executable, "-m", "sitl_scripts.capture_mission",
            "--link", f"udpout:127.0.0.1:{system.gcs_port}", "--autopilot", autopilot,
            "--object", f"{OBJECT[0]},{OBJECT[1]}", "--drop", f"{DROP[0]},{DROP[1]}",
            "--upload", "none", "--timeout", "90", *flags,
        ],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    time.sleep(2.0)  # it needs the vehicle's and the arm's heartbeats (1 Hz)
    return proc


def finished(proc: subprocess.Popen[str], system: RunningSystem) -> None:
    try:
        out, err = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    assert proc.returncode == 0, f"{out}\n{err}\n{system.diagnostics()}"
    system.check_alive()


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mavsdk_mission_raw_uploads_and_starts_the_capture(make_system: MakeSystem, autopilot):
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.mission_raw import MissionItem, MissionRaw

    system = mission_system(make_system, autopilot)
    proc = watcher(system, autopilot, "--start", "none")
    flavour = FLAVOURS[autopilot]
    plan = capture_plan(flavour, (*OBJECT, 0.0), (*DROP, 0.0))
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection(f"udpout://127.0.0.1:{system.gcs3_port}")
        vehicle = sdk.first_autopilot(10.0)
        assert vehicle is not None, "MAVSDK found no autopilot"
        # MAVSDK names its mode commands after the autopilot type, which it can still have as
        # GENERIC right after discovery when a companion's heartbeat came first: wait for it.
        wanted = 1 if autopilot == "px4" else 2  # mavsdk.Autopilot PX4, ARDUPILOT
        wait_for(
            "MAVSDK to know the autopilot",
            lambda: int(vehicle.autopilot_type()) == wanted,
            5.0,
            lambda: time.sleep(0.1),
        )
        mission = MissionRaw(vehicle)
        items = [
            MissionItem(i, it.frame, it.command, int(i == 0), 1, *it.params, it.x, it.y, it.z, 0)
            for i, it in enumerate(plan.items)
        ]
        mission.upload_mission(items)
        assert len(mission.download_mission()) == len(items)
        Action(vehicle).arm()
        mission.start_mission()
        finished(proc, system)
    finally:
        if proc.poll() is None:
            proc.kill()
        sdk.destroy()


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mavproxy_wp_load_uploads_the_capture(
    make_system: MakeSystem, autopilot: str, tmp_path: Path
):
    mavproxy = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))
    assert mavproxy, "MAVProxy is installed by the Makefile's set-up (make test)"
    flavour = FLAVOURS[autopilot]
    plan_file = tmp_path / "capture.txt"
    plan_file.write_text(wpl_text(capture_plan(flavour, (*OBJECT, 0.0), (*DROP, 0.0)).items))
    system = mission_system(make_system, autopilot)
    router = subprocess.Popen(
        [
            sys.executable, mavproxy, f"--master=udpout:127.0.0.1:{system.gcs3_port}",
            "--nowait", "--default-modules=wp", f"--state-basedir={tmp_path}",
        ],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        cwd=tmp_path, env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    seen: list[str] = []
    reader = threading.Thread(target=lambda: seen.extend(iter(router.stdout.readline, "")))  # type: ignore[union-attr]
    reader.start()

    def printed(text: str) -> bool:
        return any(text in line for line in list(seen))

    try:
        assert router.stdin is not None
        wait_for("MAVProxy to detect the vehicle", lambda: printed("online system"), 15.0, pause)
        time.sleep(2.0)  # MAVProxy fetches the vehicle's mission on connect: let that finish
        router.stdin.write(f"wp load {plan_file}\n")
        router.stdin.flush()
        wait_for(
            f"MAVProxy's upload to be ACCEPTED (it printed {seen[-5:]})",
            lambda: printed("MISSION_ACK: TYPE_MISSION: ACCEPTED"),
            15.0,
            pause,
        )
        proc = watcher(system, autopilot)  # arms and starts with MAV_CMD_MISSION_START
        finished(proc, system)
    finally:
        router.kill()
        router.wait()
        reader.join(timeout=5.0)


def test_a_capture_the_arm_cannot_make_exits_1_saying_why(make_system: MakeSystem):
    """The vision source sees no object where the vehicle goes: the capture script fails fast."""
    system = make_system(
        vehicle_flags=("--autopilot", "px4", "--start", "ground", "--sway-deg", "0"),
        vision_flags=("--object", "30,30,0"),
    )
    assert system.gcs is not None
    system.gcs.close()
    result = capture(system, "px4", f"udpout:127.0.0.1:{system.gcs_port}", timeout_s=60.0)
    assert result.returncode == 1
    assert "the arm was not on the object (never HOLDING) at the grab" in result.stderr
