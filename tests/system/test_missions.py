"""Capture missions over the real processes: the flying vehicle (both autopilot flavours), the
controller, the emulated board and the vision source. The whole capture flies with the plan
uploaded by pymavlink (both flavours); MAVSDK (MissionRaw, in-process) and MAVProxy's ``wp load``
upload the same plan, which is read back item by item and started (the vehicle takes off on it):
what they upload is what pymavlink's flights fly."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink import mavutil

from payload_ctrl.app.replay import replay
from payload_ctrl.config import load_config_text
from sitl_scripts.autopilot import FLAVOURS
from sitl_scripts.mission_plan import PlanItem, capture_plan, download, wpl_text
from sitl_scripts.vehicle import HEADING_RAD
from tests.system.conftest import MakeSystem
from tests.system.harness import RunningSystem, wait_for
from tests.system.loaded import replay_recorded

pytestmark = pytest.mark.slow

OBJECT = (2.0, 1.0)
DROP = (0.0, 2.0)


def the_plan(autopilot: str) -> list[PlanItem]:
    """The capture's items, planned for the simulated vehicle's heading."""
    return capture_plan(FLAVOURS[autopilot], (*OBJECT, 0.0), (*DROP, 0.0), HEADING_RAD).items


def assert_flies_the_plan(system: RunningSystem, autopilot: str, start: bool) -> None:
    """The vehicle holds exactly the plan (read back over pymavlink); started (here when
    ``start``, else by the client), it takes off on it."""
    link = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{system.gcs_port}", source_system=255, source_component=191
    )
    try:
        link.mav.heartbeat_send(6, 8, 0, 0, 0)  # GCS, INVALID: the vehicle learns the route
        assert link.wait_heartbeat(timeout=5.0) is not None
        vehicle = (link.target_system, 1)
        held = download(link, vehicle)
        plan = the_plan(autopilot)
        assert len(held) == len(plan)
        for got, want in zip(held, plan, strict=True):
            assert (got.frame, got.command) == (want.frame, want.command)
            assert got.params == pytest.approx(want.params, abs=1e-6)
            assert abs(got.x - want.x) <= 1 and abs(got.y - want.y) <= 1  # degE7
            assert got.z == pytest.approx(want.z, abs=1e-3)
        if start:
            link.mav.command_long_send(*vehicle, 400, 0, 1, 0, 0, 0, 0, 0, 0)  # arm
            link.mav.command_long_send(*vehicle, 300, 0, 0, 0, 0, 0, 0, 0, 0)  # MISSION_START
        reached = link.recv_match(
            type="MISSION_ITEM_REACHED",
            condition=f"MISSION_ITEM_REACHED.seq == {1 if autopilot == 'ardupilot' else 0}",
            blocking=True,
            timeout=15.0,
        )
        assert reached is not None, (
            f"the vehicle did not take off on the plan\n{system.diagnostics()}"
        )
    finally:
        link.close()


def mission_system(make_system: MakeSystem, autopilot: str, drift: str = "0,0,0") -> RunningSystem:
    system = make_system(
        vehicle_flags=(
            "--autopilot",
            autopilot,
            "--start",
            "ground",
            "--sway-deg",
            "0",
            "--gust",  # calm: in 0.3 m/s Dryden gusts the physical vehicle's hold wanders
            "0.0",  # +-3 cm, past the grab point's room toward the arm's reach; the bench
        ),  # measures capture in wind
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
    """The surface capture; on ArduPilot the drifting-object variant (the arm intercepts). Its
    recording, the vision stream in it, replays decision for decision (before: 46-66
    differences on every capture mission, the same on each replay of one: the intercept's
    timer ran on the replay's time, not at the passes the loop had made)."""
    system = mission_system(make_system, autopilot, drift)
    result = capture(system, autopilot, f"udpout:127.0.0.1:{system.gcs_port}")
    assert_captured(result, system)
    assert "capture mission: capture done" in result.stderr
    assert system.controller.stop() == 0
    replayed, inexact = replay_recorded(system.stem)
    assert replayed.same and inexact == 0, (replayed.first_divergence, replayed.notes)
    assert replayed.board["matched"] == replayed.board["recorded"] >= 20
    # a narrower work region differs, and the intercept's cause is the target stream, or, where
    # the physical vehicle's approach froze the hold at the tilt limit until the grab (PX4's
    # unshaped attitude), the grab that resumes it
    narrow = load_config_text(
        "[region]\nallowed = [{name = 'low', lo = [-0.13, -0.13, 0.0], hi = [0.13, 0.13, 0.23]}]\n"
    )
    first = replay(system.stem, narrow).first_divergence
    assert first is not None, "a narrower region changes nothing"
    causes = ("a target stream from 1/191 ", "magnet GRAB from 1/1 ")
    assert first["cause"].startswith(causes), first


@contextlib.contextmanager
def relay_to(port: int, *flags: str) -> Iterator[tuple[int, dict[str, dict[str, int]]]]:
    """``tests.mavlink.relay`` in front of UDP ``port`` with ``flags``: the port to use instead,
    and, once it stopped, its ``LATE`` and ``LOST`` counts."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "tests.mavlink.relay", "--to", str(port), *flags],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    counts: dict[str, dict[str, int]] = {}
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("READY"), line
        yield int(line.split()[1]), counts
    finally:
        out, _ = proc.communicate(timeout=10)
        for line in out.splitlines():
            key, _, rest = line.partition(" ")
            if key in ("LATE", "LOST"):
                counts[key] = json.loads(rest)


@pytest.mark.parametrize("answers", ["lost", "late"])
def test_an_ardupilot_capture_whose_gripper_answers_do_not_come_goes_on_by_the_mirror(
    make_system: MakeSystem, answers: str
):
    """Every final answer to the script's DO_GRIPPER is lost, or comes 8 s late (the script
    waits 4 x 1.5 s): the magnet state the arm mirrors says the grab and the release were done,
    and the mission goes on as if they were ACCEPTED."""
    system = mission_system(make_system, "ardupilot")
    fate = ("--lose-acks", "211") if answers == "lost" else ("--late-acks", "211:8")
    with relay_to(system.gcs_port, *fate) as (port, counts):
        result = capture(system, "ardupilot", f"udpout:127.0.0.1:{port}")
    assert_captured(result, system)
    assert "capture mission: capture done" in result.stderr
    said = result.stderr
    assert "judged by the arm's magnet mirror: grab (no answer came)" in said, result.stdout
    if answers == "lost":
        assert "grab (no answer came), release (no answer came)" in said
    else:  # the grab's late answers came into the release's wait: not taken for its own
        assert "release (no answer came)" in said or "asked again: release" in said
    withheld = counts["LOST"].get("down COMMAND_ACK 211", 0) + counts["LATE"].get("211", 0)
    assert withheld >= 2, counts


class AcksLostToTheVehicle(RunningSystem):
    """The system with a relay between the vehicle and the controller that loses every final
    answer to DO_GRIPPER on its way to the vehicle (PX4's navigator never hears it)."""

    def start(self) -> RunningSystem:
        self._relay = relay_to(self.companion_port, "--lose-acks", "211")
        port, self.relay_counts = self._relay.__enter__()
        link = self.vehicle.args.index(f"udpout:127.0.0.1:{self.companion_port}")
        self.vehicle.args[link] = f"udpout:127.0.0.1:{port}"
        return super().start()

    def close(self) -> None:
        super().close()
        self._relay.__exit__(None, None, None)


def test_a_px4_capture_whose_gripper_answers_never_reach_the_navigator_is_judged_by_the_mirror(
    make_system: MakeSystem,
):
    """The navigator waits out its payload timeout at each DO_GRIPPER, then goes on; the script,
    which only watches on PX4, judges the capture by the mirror: the magnet ON at the grab
    without GRAB_MISSED, OFF after the release."""
    system = make_system(
        kind=AcksLostToTheVehicle,
        vehicle_flags=("--autopilot", "px4", "--start", "ground", "--sway-deg", "0"),
        vision_flags=("--object", f"{OBJECT[0]},{OBJECT[1]},0"),
    )
    assert system.gcs is not None
    system.gcs.close()
    result = capture(system, "px4", f"udpout:127.0.0.1:{system.gcs_port}")
    assert_captured(result, system)
    assert "capture mission: capture done" in result.stderr
    assert result.stdout.count("no ACCEPTED within the timeout") == 2, result.stdout
    system.close()
    assert isinstance(system, AcksLostToTheVehicle)
    assert system.relay_counts["LOST"].get("down COMMAND_ACK 211", 0) >= 2


def pause() -> None:
    time.sleep(0.1)


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mavsdk_mission_raw_uploads_and_starts_the_capture(make_system: MakeSystem, autopilot):
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.mission_raw import MissionItem, MissionRaw

    system = mission_system(make_system, autopilot)
    plan = the_plan(autopilot)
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
            for i, it in enumerate(plan)
        ]
        mission.upload_mission(items)
        back = mission.download_mission()
        assert [(b.command, b.x, b.y) for b in back] == [(i.command, i.x, i.y) for i in items]
        Action(vehicle).arm()
        mission.start_mission()
        assert_flies_the_plan(system, autopilot, start=False)
    finally:
        sdk.destroy()


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mavproxy_wp_load_uploads_the_capture(
    make_system: MakeSystem, autopilot: str, tmp_path: Path
):
    mavproxy = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))
    assert mavproxy, "MAVProxy is installed by the Makefile's set-up (make test)"
    plan_file = tmp_path / "capture.txt"
    plan_file.write_text(wpl_text(the_plan(autopilot)))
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
        assert_flies_the_plan(system, autopilot, start=True)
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
