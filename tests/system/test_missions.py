"""Capture missions over the real processes: the flying vehicle (both autopilot flavours), the
controller, the emulated board and the vision source. The whole capture flies with the plan
uploaded by pymavlink, by MAVSDK 4.1 (MissionRaw's Mission Planner import, in-process) and by
MAVProxy 1.8.75 (``wp load``), on both flavours: every one captures and lands with the arm
PARKED (the capture script checks the arm's state at the touchdown)."""

from __future__ import annotations

import contextlib
import json
import math
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.recording import FROM_BOARD, read_tlog
from payload_ctrl.app.replay import replay
from payload_ctrl.board.convert import status_event
from payload_ctrl.board.reports import StatusReport
from payload_ctrl.config import load_config_text
from payload_ctrl.kinematics import default_arm, forward
from sitl_scripts.autopilot import FLAVOURS
from sitl_scripts.mission_plan import PlanItem, capture_plan
from sitl_scripts.vehicle import HEADING_RAD
from tests.clients.mavproxy_session import MavproxySession
from tests.system.conftest import MakeSystem
from tests.system.harness import RunningSystem, wait_for
from tests.system.loaded import replay_recorded

pytestmark = pytest.mark.slow

OBJECT = (2.0, 1.0)
DROP = (0.0, 2.0)


def the_plan(autopilot: str) -> list[PlanItem]:
    """The capture's items, planned for the simulated vehicle's heading."""
    return capture_plan(FLAVOURS[autopilot], (*OBJECT, 0.0), (*DROP, 0.0), HEADING_RAD).items


def mission_system(
    make_system: MakeSystem, autopilot: str, drift: str = "0,0,0", gust: str = "0.0"
) -> RunningSystem:
    system = make_system(
        vehicle_flags=(
            "--autopilot",
            autopilot,
            "--start",
            "ground",
            "--sway-deg",
            "0",
            "--gust",  # calm by default: in 0.3 m/s Dryden gusts the physical vehicle's hold
            gust,  # wanders +-3 cm, past the grab point's room; the capture bench measures wind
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


PARKED_AT_TOUCHDOWN_M = 0.005
"""How far from where the parking pose puts it the magnet may be as the vehicle touches down."""


def magnet_from_park_at_touchdown(system: RunningSystem) -> float:
    """The magnet's distance (m) from where the parking pose puts it, by the board's last STATUS
    before the vehicle disarmed after landing (the controller stopped: its recording complete)."""
    system.controller.stop()
    parser = dialect.MAVLink(None)
    parser.robust_parsing = True
    armed, touchdown_s = False, None
    for t_us, packet in read_tlog(system.tlog):
        for msg in parser.parse_buffer(packet) or []:
            source = (msg.get_srcSystem(), msg.get_srcComponent())
            if msg.get_type() == "HEARTBEAT" and source == (1, 1):  # the vehicle
                now_armed = bool(msg.base_mode & 128)  # MAV_MODE_FLAG_SAFETY_ARMED
                if armed and not now_armed:
                    touchdown_s = t_us / 1e6
                armed = now_armed
    assert touchdown_s is not None, "no disarm after landing in the recording"
    arm = default_arm()
    last = [
        m
        for t, d, m in system.recorded_board()
        if d == FROM_BOARD and isinstance(m, StatusReport) and t <= touchdown_s
    ][-1]
    q = status_event(last, arm).joints_rad
    return math.dist(forward(arm, q).end_effector, forward(arm, arm.park_rad).end_effector)


SLOW_DRIFT = "0.001,0.0005,0"
"""The drifting object (m/s): the hold at the waypoint does not follow it, and at 4.5 mm/s from
the start it lay at the work region's face by the time the physical vehicle had settled (the
capture bench measures 0.3 m/s drifts with the hover steered)."""


@pytest.mark.parametrize(
    ("autopilot", "drift"), [("px4", "0,0,0"), ("ardupilot", SLOW_DRIFT)], ids=["px4", "drift"]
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
    off_park = magnet_from_park_at_touchdown(system)
    print(f"magnet from the parking pose at the touchdown: {off_park * 1000:.1f} mm")
    assert off_park < PARKED_AT_TOUCHDOWN_M
    replayed, inexact = replay_recorded(system.stem)
    assert replayed.same and inexact == 0, (replayed.first_divergence, replayed.notes)
    assert replayed.board["matched"] == replayed.board["recorded"] >= 20
    # a narrower work region differs, and the intercept's cause is the target stream, or, where
    # the physical vehicle's approach froze the hold at the tilt limit until the grab, the grab
    # that resumes it (PX4's gripper item through the autopilot, ArduPilot's capture script)
    narrow = load_config_text(
        "[region]\nallowed = [{name = 'low', lo = [-0.13, -0.13, 0.0], hi = [0.13, 0.13, 0.23]}]\n"
    )
    first = replay(system.stem, narrow).first_divergence
    assert first is not None, "a narrower region changes nothing"
    causes = ("a target stream from 1/191 ", "magnet GRAB from 1/1 ", "magnet GRAB from 255/190 ")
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


def plan_file(tmp_path: Path, autopilot: str, client: str) -> Path:
    """The capture as ``capture_mission --plan-out`` writes it for ``client``."""
    out = tmp_path / f"capture-{client}.txt"
    subprocess.run(
        [
            sys.executable, "-m", "sitl_scripts.capture_mission", "--link", "-", "--autopilot",
            autopilot, "--object", f"{OBJECT[0]},{OBJECT[1]}", "--drop", f"{DROP[0]},{DROP[1]}",
            "--heading", str(math.degrees(HEADING_RAD)), "--plan-out", str(out),
            "--plan-for", client,
        ],
        check=True,
    )  # fmt: skip
    return out


@contextlib.contextmanager
def watched_capture(
    system: RunningSystem, autopilot: str, timeout_s: float = 90.0
) -> Iterator[list[subprocess.CompletedProcess[str]]]:
    """The capture script watching (``--upload none --start none``) while the body uploads
    and starts the mission with another client; then its result, asserted a capture done."""
    watcher = subprocess.Popen(
        [
            sys.executable, "-m", "sitl_scripts.capture_mission", "--link",
            f"udpout:127.0.0.1:{system.gcs_port}", "--autopilot", autopilot, "--upload", "none",
            "--start", "none", "--timeout", str(timeout_s),
        ],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    done: list[subprocess.CompletedProcess[str]] = []
    try:
        assert watcher.stderr is not None
        ready = watcher.stderr.readline()  # it heard the vehicle and the arm, PARKED
        assert "start the mission now" in ready, ready
        yield done
        out, err = watcher.communicate(timeout=timeout_s + 30)
    finally:
        watcher.kill()
        watcher.wait()
    done.append(subprocess.CompletedProcess(watcher.args, watcher.returncode, out, err))
    assert_captured(done[0], system)
    assert "capture mission: capture done" in err
    off_park = magnet_from_park_at_touchdown(system)
    print(f"magnet from the parking pose at the touchdown: {off_park * 1000:.1f} mm")
    assert off_park < PARKED_AT_TOUCHDOWN_M


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mavsdk_imports_uploads_and_starts_a_capture_that_lands_parked(
    make_system: MakeSystem, autopilot: str, tmp_path: Path
):
    """MAVSDK 4.1's own way (``MissionRaw.import_mission_planner_mission``, ``upload_mission``,
    ``Action.arm``, ``start_mission``) flies the capture: the script finds the grab and the
    release in the mission the vehicle holds, and the arm is PARKED at the touchdown. On
    ArduPilot the file MAVProxy loads (home line first) is refused: the import adds a home item
    of its own, the file's home line becomes a waypoint before the take-off, and Copter will
    not start AUTO from the ground so ("Auto: Missing Takeoff Cmd")."""
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.mission_raw import MissionRaw, MissionRawError

    system = mission_system(make_system, autopilot, gust="0")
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
        if autopilot == "ardupilot":
            wrong = mission.import_mission_planner_mission(
                str(plan_file(tmp_path, autopilot, "mavproxy"))
            )
            assert len(wrong.mission_items) == len(the_plan(autopilot)) + 1
            mission.upload_mission(wrong.mission_items)
            Action(vehicle).arm()
            with pytest.raises(MissionRawError):
                mission.start_mission()
            Action(vehicle).disarm()
        with watched_capture(system, autopilot):
            imported = mission.import_mission_planner_mission(
                str(plan_file(tmp_path, autopilot, "mavsdk"))
            )
            mission.upload_mission(imported.mission_items)
            Action(vehicle).arm()
            mission.start_mission()
    finally:
        sdk.destroy()


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mavproxy_wp_load_and_start_fly_a_capture_that_lands_parked(
    make_system: MakeSystem, autopilot: str, tmp_path: Path
):
    """MAVProxy 1.8.75: ``wp load``, ``arm throttle``, then ``mode auto`` on ArduPilot and
    ``long MISSION_START`` on PX4 (MAVProxy's PX4 mode names do not start a mission)."""
    system = mission_system(make_system, autopilot, gust="0")
    plan = plan_file(tmp_path, autopilot, "mavproxy")
    session = MavproxySession(
        f"udpout:127.0.0.1:{system.gcs3_port}", tmp_path, ("wp", "arm", "mode", "cmdlong")
    )
    try:
        session.expect("online system", 15.0)
        time.sleep(2.0)  # MAVProxy fetches the vehicle's mission on connect: let that finish
        with watched_capture(system, autopilot):
            session.run(f"wp load {plan}", "MISSION_ACK: TYPE_MISSION: ACCEPTED", 15.0)
            session.run("arm throttle", "Arming motors", 10.0)
            if autopilot == "ardupilot":
                session.run("mode auto", "AUTO>", 10.0)
            else:
                session.run("long MISSION_START", "COMMAND_ACK: MISSION_START: ACCEPTED", 10.0)
    finally:
        session.close()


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
