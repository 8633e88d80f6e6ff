"""The capture script's mission loop (``run_capture``) against a vehicle and an arm on one
loopback UDP socket, each step scripted: a grab whose magnet, on, was never on the object fails the
capture, and the ArduPilot script asks the grab again only while the mission holds its item."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from payload_ctrl.core.events import Refusal
from payload_ctrl.mavlink.status import PayloadStatusFlags
from sitl_scripts.autopilot import FLAVOURS
from sitl_scripts.capture_mission import CaptureError, MissionWatch, run_capture
from sitl_scripts.ground_station import (
    ARM_STATES,
    GRIPPER_GRAB,
    GRIPPER_RELEASE,
    MAGNET_STATES,
    MAV_CMD_DO_GRIPPER,
    MAV_TYPE_GRIPPER,
)
from sitl_scripts.mission_plan import (
    CaptureItemsError,
    CapturePlan,
    PlanItem,
    capture_items,
    capture_plan,
    item_messages,
)
from tests.sitl.loopback import LoopbackPeer

VEHICLE, ARM = (1, 1), (1, 169)
ARMED = 128  # MAV_MODE_FLAG_SAFETY_ARMED
FAILED, ACCEPTED = 4, 0  # MAV_RESULT
LINK_OK = int(PayloadStatusFlags.BOARD_LINK_OK)


@dataclass
class World:
    """What the vehicle and the arm report (20 Hz), changed by the test's script."""

    armed: bool = True
    current: int = 0
    reached: list[int] = field(default_factory=list)
    arm: str = "PARKED"
    magnet: str = "OFF"
    flags: int = LINK_OK
    steadily_on: bool = True
    """The arm says it is steadily on the object (ON_TARGET) whenever it is HOLDING."""
    grabs: int = 0
    """DO_GRIPPER grabs received."""
    grab_times: list[float] = field(default_factory=list)
    """When (monotonic s) each grab came."""
    actions: list[float] = field(default_factory=list)
    """Each DO_GRIPPER's param 2, in order."""
    ack_param2: int = 0
    """The answers' ``result_param2``."""

    @property
    def mirrored_flags(self) -> int:
        on = self.arm == "HOLDING" and self.steadily_on
        return self.flags | (int(PayloadStatusFlags.ON_TARGET) if on else 0)


Answer = Callable[[World, float], int]
"""(the world, DO_GRIPPER param 2) -> the MAV_RESULT the arm answers (the world changed first)."""


class Peers(LoopbackPeer):
    """A vehicle (1/1) and an arm (1/169) behind one loopback UDP socket."""

    def __init__(self, answer: Answer) -> None:
        super().__init__(0.01)
        self.world = World()
        self.answer = answer
        self.items: list[PlanItem] = []
        """The mission the vehicle holds."""
        self.peer: tuple[str, int] | None = None
        self.lock = threading.Lock()
        self._senders = {
            src: mavlink2.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
            for src in (VEHICLE, ARM)
        }

    def send(self, src: tuple[int, int], msg: mavlink2.MAVLink_message) -> None:
        if self.peer is not None:
            self.sock.sendto(msg.pack(self._senders[src]), self.peer)

    def reach(self, seq: int) -> None:
        """The vehicle reports item ``seq`` reached and the next one current."""
        w = self.world
        w.reached.append(seq)
        w.current = seq + 1
        self.send(VEHICLE, mavlink2.MAVLink_mission_item_reached_message(seq))
        self.send(VEHICLE, mavlink2.MAVLink_mission_current_message(w.current, 9))

    def _mirror(self) -> None:
        w = self.world
        mode = ARMED if w.armed else 0
        self.send(VEHICLE, mavlink2.MAVLink_heartbeat_message(2, 3, mode, 0, 4, 3))
        self.send(VEHICLE, mavlink2.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        self.send(VEHICLE, mavlink2.MAVLink_mission_current_message(w.current, 9))
        self.send(ARM, mavlink2.MAVLink_heartbeat_message(MAV_TYPE_GRIPPER, 8, 0, 0, 4, 3))
        state = ARM_STATES.index(w.arm) | MAGNET_STATES.index(w.magnet) << 8
        self.send(ARM, mavlink2.MAVLink_named_value_int_message(0, b"PC_STATE", state))
        self.send(ARM, mavlink2.MAVLink_named_value_int_message(0, b"PC_FLAGS", w.mirrored_flags))

    def _serve_mission(self, msg: mavlink2.MAVLink_message) -> None:
        """The vehicle's side of a mission download (its plan: ``items``)."""
        gcs = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.get_type() == "MISSION_REQUEST_LIST":
            self.send(VEHICLE, mavlink2.MAVLink_mission_count_message(*gcs, len(self.items), 0))
        elif msg.get_type() == "MISSION_REQUEST_INT":
            self.send(VEHICLE, item_messages(self.items, gcs)[msg.seq])

    def _run(self) -> None:
        parser = mavlink2.MAVLink(None)
        due = 0.0
        while not self._stop.is_set():
            try:
                data, self.peer = self.sock.recvfrom(2048)
            except TimeoutError:
                data = b""
            with self.lock:
                for msg in parser.parse_buffer(data) or []:
                    if msg.get_type() == "COMMAND_LONG" and msg.command == MAV_CMD_DO_GRIPPER:
                        if msg.param2 == GRIPPER_GRAB:
                            self.world.grab_times.append(time.monotonic())
                        self.world.actions.append(msg.param2)
                        result = self.answer(self.world, msg.param2)
                        self._mirror()  # what the answer changed, before the answer
                        ack = mavlink2.MAVLink_command_ack_message(
                            211, result, 0, self.world.ack_param2, 255, 190
                        )
                        self.send(ARM, ack)
                    elif msg.get_type() == "MISSION_SET_CURRENT":
                        self.world.current = msg.seq
                    else:
                        self._serve_mission(msg)
                if time.monotonic() >= due:
                    due = time.monotonic() + 0.05
                    self._mirror()


def watching(peers: Peers) -> MissionWatch:
    watch = MissionWatch(peers.url, sysid=1)
    watch.ack_wait_s = 0.3
    return watch


def plan(autopilot: str) -> CapturePlan:
    return capture_plan(FLAVOURS[autopilot], (2.0, 1.0, 0.0), (0.0, 2.0, 0.0))


def fly(peers: Peers, autopilot: str, timeout_s: float, steps: Callable[[Peers], None]) -> None:
    """``run_capture`` on ``peers`` while ``steps`` scripts the vehicle (in a thread)."""
    watch = watching(peers)
    peers.items = plan(autopilot).items
    flying = threading.Thread(target=steps, args=(peers,))
    try:
        flying.start()
        run_capture(watch, FLAVOURS[autopilot], lambda _: plan(autopilot), False, False, timeout_s)
    finally:
        flying.join()
        watch.link.close()


def fly_through(
    peers: Peers, items: int, grab: int, release: int, holding: Callable[[World], None]
) -> None:
    """The vehicle flying items 1 .. ``items`` - 1: at the grab and the release the script moves
    the mission on (waited for, 5 s at most), each other item is reached 0.1 s apart, the arm
    HOLDING at the item before the grab (``holding`` called then) and MOVING at the others;
    then the arm PARKED and the vehicle disarmed."""
    time.sleep(0.3)
    for seq in range(1, items):
        if seq in (grab, release):
            end = time.monotonic() + 5.0
            while peers.world.current == seq and time.monotonic() < end:
                time.sleep(0.02)
            continue
        with peers.lock:
            peers.world.arm = "HOLDING" if seq == grab - 1 else "MOVING"
            if seq == grab - 1:
                holding(peers.world)
            peers.reach(seq)
        time.sleep(0.1)
    with peers.lock:
        peers.world.arm = "PARKED"
    time.sleep(0.3)
    with peers.lock:
        peers.world.armed = False


def test_a_px4_capture_whose_grab_magnetised_beside_the_object_fails():
    """PX4's navigator goes on after the arm's grab (the script only watches): the magnet came
    on beside the object (ON with GRAB_MISSED in PC_FLAGS), and the release and the landing
    that follow do not make the capture a success."""
    p = plan("px4")

    def steps(peers: Peers) -> None:
        time.sleep(0.3)
        for seq in range(p.grab_seq):
            with peers.lock:
                peers.world.arm = "HOLDING" if seq == p.grab_seq - 1 else "MOVING"
                peers.reach(seq)
            time.sleep(0.1)
        with peers.lock:  # the mission's DO_GRIPPER: magnetised beside the object
            peers.world.magnet, peers.world.flags = "ON", int(PayloadStatusFlags.GRAB_MISSED)
        time.sleep(0.3)
        for seq in range(p.grab_seq, len(p.items)):
            with peers.lock:
                if seq == p.release_seq:
                    peers.world.magnet, peers.world.flags = "OFF", 0
                peers.reach(seq)
            time.sleep(0.1)
        with peers.lock:
            peers.world.current = len(p.items) - 1  # landed on the last item
            peers.world.armed = False

    with (
        Peers(lambda w, a: FAILED) as peers,
        pytest.raises(CaptureError, match="grab missed the object"),
    ):
        fly(peers, "px4", 8.0, steps)


def test_the_ardupilot_script_asks_the_grab_again_only_while_the_mission_holds_its_item():
    """The arm answers each grab FAILED (never on the object in its wait). The first time the
    NAV_SCRIPT_TIME item still holds the vehicle: the grab is asked again. The second time its
    timeout has moved the mission on: the capture fails, and no grab is asked over the next
    item's way (the arm would grab wherever it then is)."""
    p = plan("ardupilot")

    def answer(world: World, action: float) -> int:
        if action != GRIPPER_GRAB:
            return FAILED
        world.grabs += 1
        if world.grabs == 2:  # the item's timeout: the vehicle goes on
            world.reached.append(p.grab_seq)
            world.current = p.grab_seq + 1
        if world.grabs >= 3:  # a late grab would take, wherever the arm is
            world.magnet = "ON"
            return ACCEPTED
        return FAILED

    def steps(peers: Peers) -> None:
        time.sleep(0.3)
        with peers.lock:
            peers.world.arm = "HOLDING"
            peers.world.current = p.grab_seq

    with (
        Peers(answer) as peers,
        pytest.raises(CaptureError, match="answered grab with MAV_RESULT 4"),
    ):
        fly(peers, "ardupilot", 5.0, steps)
    assert peers.world.grabs == 2


def test_after_a_missed_grab_the_ardupilot_script_grabs_again_with_no_release_between():
    """The arm answers the first grab MISSED (the magnet on beside the object, GRAB_MISSED): the
    script asks the grab again at once, the magnet still on (the arm holds it on the object and
    judges it anew); the only release is the mission's own, at its release item."""
    p = plan("ardupilot")

    def answer(world: World, action: float) -> int:
        if action != GRIPPER_GRAB:
            world.magnet, world.flags, world.ack_param2 = "OFF", LINK_OK, 0
            return ACCEPTED
        world.grabs += 1
        world.magnet = "ON"
        if world.grabs == 1:
            world.flags = LINK_OK | int(PayloadStatusFlags.GRAB_MISSED)
            world.ack_param2 = int(Refusal.MISSED)
            return FAILED
        world.flags, world.ack_param2 = LINK_OK, 0
        return ACCEPTED

    def steps(peers: Peers) -> None:
        fly_through(peers, len(p.items), p.grab_seq, p.release_seq, lambda world: None)

    with Peers(answer) as peers:
        fly(peers, "ardupilot", 10.0, steps)
    assert peers.world.actions == [GRIPPER_GRAB, GRIPPER_GRAB, GRIPPER_RELEASE]


def test_the_ardupilot_script_grabs_only_once_the_arm_says_it_is_steadily_on_the_object():
    """The arm intercepts the object (HOLDING) a second before it says it is steadily on it
    (ON_TARGET): a vehicle still closing on the object. The grab waits for ON_TARGET; answered
    FAILED, it is asked again only once ON_TARGET, gone for a second, shows again; the capture
    then goes on to its end."""
    p = plan("ardupilot")
    on_at: list[float] = []
    """When (monotonic s) ON_TARGET showed, each time."""

    def steadily_on_later(world: World) -> None:
        world.steadily_on = False

        def on() -> None:
            on_at.append(time.monotonic())
            world.steadily_on = True

        threading.Timer(1.0, on).start()

    def answer(world: World, action: float) -> int:
        if action != GRIPPER_GRAB:
            world.magnet = "OFF"
            return ACCEPTED
        world.grabs += 1
        if world.grabs == 1:  # not on the object after all
            steadily_on_later(world)
            return FAILED
        world.magnet = "ON"
        return ACCEPTED

    def steps(peers: Peers) -> None:
        fly_through(peers, len(p.items), p.grab_seq, p.release_seq, steadily_on_later)

    with Peers(answer) as peers:
        fly(peers, "ardupilot", 10.0, steps)
    times = peers.world.grab_times
    assert len(times) == 2 and len(on_at) == 2, (times, on_at)
    assert on_at[0] <= times[0] < on_at[1] <= times[1], (times, on_at)


def test_the_ardupilot_script_grabs_at_the_grab_item_of_the_mission_the_vehicle_holds():
    """The mission as MAVSDK's Mission Planner import uploads it: its own home item first, the
    file's home line a waypoint, every item one further on. The script finds the grab and the
    release in the mission it downloads and commands each there (the plan's own numbers are
    waypoints now: a grab there magnetises wherever the arm is), and the capture ends with the
    arm PARKED at the touchdown."""
    p = plan("ardupilot")
    held = [p.items[0], *p.items]
    grab, release = p.grab_seq + 1, p.release_seq + 1
    asked: list[tuple[float, int]] = []

    def answer(world: World, action: float) -> int:
        asked.append((action, world.current))
        world.magnet = "ON" if action == GRIPPER_GRAB else "OFF"
        return ACCEPTED

    def steps(peers: Peers) -> None:
        fly_through(peers, len(held), grab, release, lambda world: None)

    with Peers(answer) as peers:
        watch = watching(peers)
        peers.items = held
        flying = threading.Thread(target=steps, args=(peers,))
        try:
            flying.start()
            run_capture(watch, FLAVOURS["ardupilot"], lambda _: p, False, False, 8.0)
        finally:
            flying.join()
            watch.link.close()
    assert asked == [(GRIPPER_GRAB, grab), (0.0, release)]


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_the_capture_items_are_found_by_what_they_are(autopilot):
    p = plan(autopilot)
    shifted = capture_items([p.items[0], *p.items], FLAVOURS[autopilot])
    assert (shifted.grab_seq, shifted.release_seq) == (p.grab_seq + 1, p.release_seq + 1)
    with pytest.raises(CaptureItemsError, match="no grab item"):
        capture_items([it for i, it in enumerate(p.items) if i != p.grab_seq], FLAVOURS[autopilot])
    with pytest.raises(CaptureItemsError, match="no release item after the grab"):
        capture_items(p.items[: p.release_seq], FLAVOURS[autopilot])


def test_plan_out_writes_the_plan_with_no_link(tmp_path: Path) -> None:
    """docs/missions.md's MAVProxy recipe: ``--autopilot ardupilot --plan-out capture.txt
    --heading DEG``, no ``--link`` (nothing is flown); the file is a QGC WPL 110 plan."""
    from sitl_scripts.capture_mission import main

    out = tmp_path / "capture.txt"
    assert main(["--autopilot", "ardupilot", "--plan-out", str(out), "--heading", "90"]) == 0
    lines = out.read_text(encoding="utf-8").splitlines()
    assert lines[0] == "QGC WPL 110"
    assert len(lines) > 3
