"""Capture missions over standard MAVLink: plan, upload, arm, start, follow; exit 1 saying why.

The MBZIRC-style surface capture of ``sitl_scripts.mission_plan`` (``--drift`` makes the object
move: the drifting-object variant). The arm tracks the object from the vision source's targets
(``sitl_scripts.vision``); the grab and the release are the mission's payload steps:

- PX4: the mission's DO_GRIPPER items; the navigator sends them to the components and holds the
  mission until the arm ACKs ACCEPTED (magnet on / off), so this script only watches.
- ArduPilot: the mission holds in NAV_SCRIPT_TIME (timeout = the longest wait); when the vehicle
  reports that item current and the arm is intercepting the object (HOLDING: without a track a
  grab is a plain magnet command, answered done with nothing under it) and says it is steadily
  on it (ON_TARGET in its PC_FLAGS mirror: ``wait_on_target``), this script sends
  MAV_CMD_DO_GRIPPER to the arm (through the autopilot's routing), again after each FAILED (the
  arm never on the object in its wait) while the item holds, and, once it is ACCEPTED, moves the
  mission on with MISSION_SET_CURRENT (sent again until MISSION_CURRENT shows the next item). When
  the arm's final answer does not come in time (lost, or later than the script waits), the magnet
  state the arm mirrors decides (``MissionWatch.judged``): a grab with the magnet ON and not
  GRAB_MISSED is done, as if ACCEPTED (the timeline and the last line say so); OFF or GRAB_MISSED
  is a grab that did not take, as a FAILED or MISSED answer; still switching, it is read again
  until it settles (bounded). An ACCEPTED the magnet does not show is a late answer to the
  DO_GRIPPER before: the command is asked again.

The grab and the release are the items of the mission the vehicle holds (downloaded once this
script uploaded it, or once another client armed the vehicle: ``held_capture``), found by what
they are, never by where this script's plan put them: another client may number them otherwise.

Success: the arm holding the object's point (HOLDING) at the grab step and the magnet reported
ON, OFF after the release, the vehicle landed and disarmed at the end with the arm PARKED (it
parks by itself as the vehicle descends: docs/missions.md). Anything else exits 1 with the
reason on stderr.

Run: ``python -m sitl_scripts.capture_mission --link udpout:127.0.0.1:14550 --autopilot px4
--object 6,2``. ``--upload none`` leaves the upload (and ``--start none`` the start) to another
client (MAVSDK, MAVProxy's ``wp load``): the script says on stderr when it watches.
``--plan-out FILE --plan-for mavsdk`` writes the plan without ArduPilot's home line, which
MAVSDK's Mission Planner import adds itself.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from payload_ctrl.app.wiring import controller_settings
from payload_ctrl.config import default_config
from payload_ctrl.core.events import Refusal
from payload_ctrl.mavlink.status import PayloadStatusFlags
from payload_ctrl.tools.args import (
    Parser,
    mavlink_url,
    number,
    numbers,
    whole_number,
    writable_file,
)
from sitl_scripts.autopilot import FLAVOURS, Flavour
from sitl_scripts.ground_station import (
    GRIPPER_GRAB,
    GRIPPER_RELEASE,
    MAV_CMD_DO_GRIPPER,
    NO_ANSWER,
    RESULT_NAMES,
    GroundStation,
)
from sitl_scripts.mission_plan import (
    CaptureItemsError,
    CapturePlan,
    UploadError,
    capture_items,
    capture_plan,
    download,
    upload,
)

PLAN_REACH_M = 10_000.0
"""The farthest a planned point lies from home, each way (m)."""
MAV_CMD_MISSION_START = 300
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_FAILED = 4
STALE_ANSWERS = 4
"""The most late answers to one earlier DO_GRIPPER (one a send; ``GroundStation.command`` sends
at most four times)."""
SWITCHING_WAIT_S = controller_settings(default_config()).magnet_timeout_s + 1.0
"""How long a magnet the mirror shows still switching is waited for when the answer to its
command did not come (s): the arm's magnet timeout (its default), which ends the switch either
way, and two mirror periods (2 Hz)."""


class CaptureError(RuntimeError):
    """Why the capture did not succeed."""


class MissionWatch(GroundStation):
    """The ground station, also tracking the vehicle's heartbeat and mission progress."""

    def __init__(self, url: str, sysid: int) -> None:
        super().__init__(url)
        self.vehicle = (sysid, 1)
        self.vehicle_seen = False
        self.heading_rad: float | None = None
        """The vehicle's yaw (rad from north), from its ATTITUDE."""
        self.armed = False
        self.current = -1
        self.reached: list[int] = []
        self.missed_at: int | None = None
        """The mission item during which the arm last showed its grab missed the object
        (``GRAB_MISSED`` in its PC_FLAGS mirror: the magnet on beside it until a release)."""
        self.magnet_during: dict[int, set[str]] = {}
        self.arm_at_touchdown = "?"
        """The arm's state as the vehicle disarmed (after landing)."""
        self.arm_during: dict[int, set[str]] = {}

    def _observe(self, msg: Any) -> None:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        kind = msg.get_type()
        if src == self.vehicle:
            if kind == "HEARTBEAT":
                self.vehicle_seen = True
                armed = bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
                if self.armed and not armed:
                    self.arm_at_touchdown = self.arm_state
                    self.log("disarmed", arm=self.arm_state)
                self.armed = armed
            elif kind == "ATTITUDE":
                self.heading_rad = msg.yaw
            elif kind == "MISSION_CURRENT" and msg.seq != self.current:
                self.current = msg.seq
                self.log("mission current", seq=msg.seq)
                self._note_states()
            elif kind == "MISSION_ITEM_REACHED":
                self.reached.append(msg.seq)
                self.log("item reached", seq=msg.seq)
            elif kind == "STATUSTEXT":
                self.log("vehicle says", text=msg.text)
            return
        if self.target is not None and src != self.target:
            return  # another system's arm
        if self.target is None and msg.get_srcSystem() != self.vehicle[0]:
            return
        super()._observe(msg)
        mirror = kind == "NAMED_VALUE_INT" and msg.name == "PC_FLAGS"
        if mirror and self.flags & PayloadStatusFlags.GRAB_MISSED:  # on beside it until a release
            self.missed_at = self.current
        self._note_states()

    def _note_states(self) -> None:
        """What the arm and the magnet were in while the current item ran."""
        self.magnet_during.setdefault(self.current, set()).add(self.magnet_state)
        self.arm_during.setdefault(self.current, set()).add(self.arm_state)

    def gripper(self, name: str, action: float) -> int:
        """MAV_CMD_DO_GRIPPER ``action`` to the arm: its final MAV_RESULT, or the one its
        mirrored magnet state tells (``judged``) when none came in time (lost or late).

        An ACCEPTED the magnet does not show (a fresh mirror), or a MISSED to a release (only a
        grab is answered MISSED), is a late answer to an earlier DO_GRIPPER (an ACK names the
        command, not which send of it): the command is asked again, a re-send while it runs, at
        most ``STALE_ANSWERS`` times.
        """
        for _ in range(STALE_ANSWERS):
            result = self.command(name, MAV_CMD_DO_GRIPPER, (0.0, action))
            if result == NO_ANSWER:
                return self.judged(name, action, "no answer came")
            if result != MAV_RESULT_ACCEPTED:
                if action == GRIPPER_RELEASE and self.last_result_param2 == Refusal.MISSED:
                    # MISSED answers only a grab: a late answer to the grab before this release
                    self.log("stale answer", name=name, result_param2=self.last_result_param2)
                    continue
                return result
            self.wait_for_fresh_state()
            if self._magnet_at(action):
                return result
            self.log("stale answer", name=name, magnet=self.magnet_state)
        return self.judged(name, action, "only ACCEPTED answers the magnet did not show")

    def judged(self, name: str, action: float, why: str) -> int:
        """The MAV_RESULT the arm's mirror (a PC_STATE and PC_FLAGS sent from now on) tells for
        DO_GRIPPER ``action``: ACCEPTED when the magnet is where the action puts it (a grab: ON
        and not GRAB_MISSED); FAILED with MISSED in ``last_result_param2`` for GRAB_MISSED;
        FAILED otherwise. A magnet still switching is read again until it settles, at most
        ``SWITCHING_WAIT_S``."""
        grab = action == GRIPPER_GRAB
        end = time.monotonic() + SWITCHING_WAIT_S
        while True:
            self.wait_for_fresh_state()
            missed = grab and bool(self.flags & PayloadStatusFlags.GRAB_MISSED)
            switching = self.magnet_state in ("MAGNETISING", "DEMAGNETISING")
            done = self._magnet_at(action)
            if missed or done or not switching or time.monotonic() > end:
                break
        self.last_result_param2 = int(Refusal.MISSED) if missed else 0
        result = MAV_RESULT_ACCEPTED if done else MAV_RESULT_FAILED
        self.log(
            "judged",
            name=name,
            why=why,
            magnet=self.magnet_state,
            grab_missed=missed,
            result=RESULT_NAMES[result],
        )
        return result

    def _magnet_at(self, action: float) -> bool:
        """Whether the mirror shows the magnet where DO_GRIPPER ``action`` puts it."""
        if action == GRIPPER_GRAB:
            return self.magnet_state == "ON" and not self.flags & PayloadStatusFlags.GRAB_MISSED
        return self.magnet_state == "OFF"


def move_on(gcs: MissionWatch, seq: int, tries: int = 3, wait_s: float = 1.0) -> None:
    """Move the mission past item ``seq`` with MISSION_SET_CURRENT ``seq + 1``, sent again
    until the vehicle's MISSION_CURRENT shows it moved (the message has no ACK; the autopilot
    answers it with MISSION_CURRENT); raise ``CaptureError`` after ``tries`` silent waits of
    ``wait_s`` (s)."""
    for _ in range(tries):
        if gcs.current != seq:
            return  # moved on (also by itself, its timeout out: a set-current would rewind it)
        gcs.link.mav.send(mavlink2.MAVLink_mission_set_current_message(*gcs.vehicle, seq + 1))
        end = time.monotonic() + wait_s
        while gcs.current == seq and time.monotonic() < end:
            gcs.pump(0.05)
    if gcs.current != seq:
        return
    raise CaptureError(f"the vehicle did not move the mission on from item {seq}")


def run_capture(
    gcs: MissionWatch,
    flavour: Flavour,
    plan_for: Callable[[float], CapturePlan],
    do_upload: bool,
    do_start: bool,
    timeout_s: float,
) -> None:
    """Fly the capture planned by ``plan_for(the vehicle's heading, rad)``; raise
    ``CaptureError`` saying why it failed."""
    end = time.monotonic() + timeout_s
    while not gcs.vehicle_seen or gcs.target is None or gcs.heading_rad is None:
        if time.monotonic() > end:
            raise CaptureError("no vehicle, no arm or no vehicle attitude heard")
        gcs.pump(0.1)
    gcs.wait_for_state("PARKED")
    if do_upload:
        items = plan_for(gcs.heading_rad).items
        try:
            upload(gcs.link, gcs.vehicle, items)
        except UploadError as e:
            raise CaptureError(str(e)) from e
        gcs.log("uploaded", items=len(items))
    if do_start:
        if gcs.command("arm", MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), target=gcs.vehicle) != 0:
            raise CaptureError("the vehicle refused to arm")
    else:  # another client uploads and starts: its mission is the vehicle's once it is armed
        print("capture mission: watching; start the mission now", file=sys.stderr, flush=True)
        while not gcs.armed:
            if time.monotonic() > end:
                raise CaptureError(f"the vehicle was not armed within {timeout_s:g} s")
            gcs.pump(0.1)
    plan = held_capture(gcs, flavour)
    start = (0.0, 0.0)
    if do_start and gcs.command("start", MAV_CMD_MISSION_START, start, target=gcs.vehicle) != 0:
        raise CaptureError("the vehicle refused MISSION_START")
    served: set[int] = set()
    started = False
    while True:
        if time.monotonic() > end:
            raise CaptureError(f"mission not done within {timeout_s:g} s (at {gcs.current})")
        gcs.pump(0.05)
        started = started or gcs.armed
        seq = gcs.current
        payload_step = seq in (plan.grab_seq, plan.release_seq) and seq not in served
        if seq == plan.grab_seq + 1 and "HOLDING" not in gcs.arm_during.get(plan.grab_seq, set()):
            raise CaptureError("the arm was not on the object (never HOLDING) at the grab")
        if not flavour.carries_gripper and payload_step:
            served.add(seq)
            grab = seq == plan.grab_seq
            action, name = (GRIPPER_GRAB, "grab") if grab else (GRIPPER_RELEASE, "release")
            if grab and not wait_on_target(gcs, seq, end):
                continue
            gcs.missed_at = None
            result = gcs.gripper(name, action)
            # FAILED: no goal on the object in its wait, or the magnet, on, never on it
            # (MISSED: on beside it; a grab now holds it on the object again and judges it
            # anew, with no magnet cycle); ask again while the NAV_SCRIPT_TIME item holds the
            # vehicle there (its timeout ends the tries; the mission's release item then turns
            # off a magnet on from a miss)
            while grab and result == MAV_RESULT_FAILED and gcs.current == seq:
                if not wait_on_target(gcs, seq, end):
                    break
                gcs.missed_at = None
                result = gcs.gripper(name, action)
            if result != 0:
                raise CaptureError(f"the arm answered {name} with MAV_RESULT {result}")
            move_on(gcs, seq)
        if started and not gcs.armed and gcs.reached[-1:] == [len(plan.items) - 1]:
            break
    during_grab = gcs.magnet_during.get(plan.grab_seq + 1, set()) | gcs.magnet_during.get(
        plan.grab_seq, set()
    )
    if gcs.missed_at is not None:
        raise CaptureError("the arm's grab missed the object (the magnet, on, never on it)")
    if "ON" not in during_grab:
        raise CaptureError(f"the magnet never reported ON at the grab (saw {sorted(during_grab)})")
    if gcs.magnet_state != "OFF":
        raise CaptureError(f"the magnet is {gcs.magnet_state} after the release")
    if gcs.arm_at_touchdown != "PARKED":
        raise CaptureError(f"the arm was {gcs.arm_at_touchdown}, not PARKED, at the touchdown")


def wait_on_target(gcs: MissionWatch, seq: int, end: float) -> bool:
    """Wait until the arm intercepts the object (HOLDING: without a track a grab would be a
    plain magnet command, answered done with nothing under it) and says it is steadily on it
    (ON_TARGET in the PC_FLAGS mirror: a vehicle still closing on the object passes it through
    the arm's room); False when the mission left item ``seq`` first (its own timeout ends the
    wait: then "never HOLDING"), CaptureError past ``end`` (monotonic s)."""
    while not (gcs.arm_state == "HOLDING" and gcs.flags & PayloadStatusFlags.ON_TARGET):
        if gcs.current != seq:
            return False
        if time.monotonic() > end:
            if gcs.arm_state == "HOLDING":
                raise CaptureError("the arm was never steadily on the object (ON_TARGET)")
            raise CaptureError("the arm never intercepted the object at the grab")
        gcs.pump(0.05)
    return gcs.current == seq


def held_capture(gcs: MissionWatch, flavour: Flavour) -> CapturePlan:
    """The capture as the vehicle holds it: its mission downloaded, and the grab and release
    items found in it (``capture_items``), whoever uploaded it and however they numbered it."""
    try:
        plan = capture_items(download(gcs.link, gcs.vehicle), flavour)
    except (UploadError, CaptureItemsError) as e:
        raise CaptureError(str(e)) from e
    gcs.log("mission held", items=len(plan.items), grab=plan.grab_seq, release=plan.release_seq)
    return plan


def _answers_not_taken(gcs: MissionWatch) -> str:
    """What the last line adds about DO_GRIPPER answers the script went without: the steps the
    mirror judged, and late answers to an earlier one it asked again after ("" if none)."""
    judged = [f"{e.detail['name']} ({e.detail['why']})" for e in gcs.timeline if e.what == "judged"]
    stale = [e.detail["name"] for e in gcs.timeline if e.what == "stale answer"]
    out = f"; judged by the arm's magnet mirror: {', '.join(judged)}" if judged else ""
    if stale:
        out += f"; late answers the magnet did not show, asked again: {', '.join(stale)}"
    return out


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="python -m sitl_scripts.capture_mission")
    parser.add_argument(
        "--link",
        type=mavlink_url,
        help="pymavlink URL of the ground-station link (not needed with --plan-out)",
    )
    parser.add_argument("--autopilot", choices=sorted(FLAVOURS), required=True)
    parser.add_argument(
        "--sysid", type=whole_number(1, 255, "a system id"), default=1, help="the vehicle's"
    )
    place = numbers(2, "north,east in metres", -PLAN_REACH_M, PLAN_REACH_M)
    parser.add_argument("--object", type=place, default="6,2", help="object north,east (m)")
    parser.add_argument("--drop", type=place, default="0,6", help="drop point north,east (m)")
    parser.add_argument("--upload", choices=("pymavlink", "none"), default="pymavlink")
    parser.add_argument("--start", choices=("arm", "none"), default="arm")
    parser.add_argument(
        "--plan-out", type=writable_file, help="write the plan as a QGC WPL 110 file and exit"
    )
    parser.add_argument(
        "--plan-for",
        choices=("mavproxy", "mavsdk"),
        default="mavproxy",
        help="the client that loads --plan-out: mavsdk's import adds the home item itself",
    )
    parser.add_argument(
        "--heading",
        type=number(-360.0, 360.0, "deg"),
        help="the vehicle's heading (deg from north) to plan for; default: as it reports it"
        " (--plan-out: 0)",
    )
    parser.add_argument(
        "--timeout", type=number(0.0, 3600.0, "s", open_lo=True), default=120.0, help="(s)"
    )
    parser.add_argument("--json", type=writable_file, help="write the timeline here")
    args = parser.parse_args(argv)
    flavour = FLAVOURS[args.autopilot]
    on, oe = args.object
    dn, de = args.drop

    def plan_for(heading_rad: float) -> CapturePlan:
        if args.heading is not None:
            heading_rad = math.radians(args.heading)
        return capture_plan(flavour, (on, oe, 0.0), (dn, de, 0.0), heading_rad)

    if args.plan_out:
        from sitl_scripts.mission_plan import wpl_text

        items = plan_for(0.0).items
        if args.plan_for == "mavsdk" and flavour.home_is_item_0:
            items = items[1:]  # MAVSDK's import adds a home item, a copy of the first one
        with open(args.plan_out, "w", encoding="utf-8") as f:
            f.write(wpl_text(items))
        return 0
    if args.link is None:
        parser.error("the following arguments are required: --link (unless --plan-out)")
    try:
        gcs = MissionWatch(args.link, args.sysid)
    except OSError as exc:
        parser.error(f"argument --link: {args.link}: {exc.strerror or exc}")
    try:
        run_capture(
            gcs, flavour, plan_for, args.upload != "none", args.start != "none", args.timeout
        )
        ok, why = True, "capture done"
    except (CaptureError, TimeoutError) as failure:
        ok, why = False, str(failure)
        if gcs.magnet_state not in ("OFF", "?"):
            why += f" (the arm reports the magnet {gcs.magnet_state})"
    why += _answers_not_taken(gcs)
    for e in gcs.timeline:
        print(f"{e.t_s:8.3f}  {e.what:<15} {json.dumps(e.detail)}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump([e.__dict__ for e in gcs.timeline], f, indent=1)
    print(f"capture mission: {why}", file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
