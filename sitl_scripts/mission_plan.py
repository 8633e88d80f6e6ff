"""Capture missions as a ground station plans them, in standard MAVLink items only.

``capture_plan`` lays out the MBZIRC-style surface capture: take off, fly above the object,
descend over it, the payload step, climb, fly to the drop point, release, climb, land (the arm
parks as the vehicle descends). ``capture_items`` finds the payload steps in a mission as the
vehicle holds it. The payload step
depends on the autopilot (docs/missions.md): on PX4 a DO_GRIPPER item, which the navigator sends
to the components and waits for; on ArduPilot, whose DO_GRIPPER drives only its own gripper, a
NAV_SCRIPT_TIME hold whose timeout bounds the wait, with the grab commanded by the companion-side
script when the vehicle reaches it (``sitl_scripts.capture_mission``).

The same plan goes out as MISSION_ITEM_INT messages, as a QGC WPL 110 file (MAVProxy's
``wp load``, Mission Planner) or as MAVSDK MissionRaw items.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from functools import partial
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import common as mavlink2

from payload_ctrl.core.events import MagnetAction
from payload_ctrl.mavlink.ids import GRIPPER_ACTION_GRAB, GRIPPER_ACTION_RELEASE
from payload_ctrl.vectors import Vec3
from sitl_scripts.autopilot import (
    DO_GRIPPER,
    NAV_LAND,
    NAV_SCRIPT_TIME,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    Flavour,
    Geo,
)

FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FRAME_MISSION = 2
SCRIPT_GRAB, SCRIPT_RELEASE = float(MagnetAction.GRAB), float(MagnetAction.RELEASE)
"""NAV_SCRIPT_TIME param 1 (the script's command number) of the grab hold and of the release:
the magnet action numbers (MOVE param 2), none of which a DO_GRIPPER author reads as another
action (2, GRIPPER_ACTION_HOLD, is not one of them)."""

GRAB_POINT_M: Vec3 = (0.10, 0.09, 0.23)
"""Where the grab waypoint puts the object from the arm base (m: forward, right, down; level
frame, arm base at the vehicle's centre), the magnet 10 deg from straight down there. Every
point within 40 mm of it is a target the default arm takes (tests/sitl/test_missions.py checks
it), against under 15 mm at the point straight ahead (0.10, 0, 0.28), which is also 0.10 m from
the joint-1 axis, where a small drift turns joint 1 fast. That room is what the arm can follow of
the vehicle's hover wander in the gusts."""
GRAB_SETTLE_S = 3.0
"""How long the grab waypoint holds (NAV_WAYPOINT param 1, s) before the grab item: a vehicle
arriving at the waypoint's radius still closes on it (the simulated ArduPilot and PX4 holds at
their default gains are 1.4-1.8 cm off and 2.5-3.5 cm/s 3 s after coming within 0.3 m, 6-8 cm
and 3.5-6.7 cm/s after 2 s), and a grab asked sooner magnetises while the object still slides
through the arm's room (PX4 gives the grab one attempt)."""
RELEASE_SETTLE_S = 3.0
"""How long the waypoint after the release holds (param 1, s) before the descent: the EPM's duty
limiter can hold a release back seconds after the grabs (a system test saw its answer 4.75 s
after the ask, the ArduPilot plan's 3 s release hold over), and the arm parks on the descent
only once the magnet is OFF; a park begun as the vehicle lands is still MOVING at the
touchdown."""
GRAB_WINDOW_S = 20.0
"""How long the ArduPilot plan's NAV_SCRIPT_TIME holds the vehicle over the object (s): the grab,
and a new one after each that failed or missed (the magnet, on from a miss, kept on), fit in it."""


def grab_position(object_ned_m: Vec3, heading_rad: float) -> tuple[float, float]:
    """North, east (m) of the vehicle that puts ``object_ned_m`` at ``GRAB_POINT_M`` for a
    vehicle heading ``heading_rad`` (rad from north)."""
    fwd, right, _ = GRAB_POINT_M
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    return (object_ned_m[0] - (c * fwd - s * right), object_ned_m[1] - (s * fwd + c * right))


class PlanItem(NamedTuple):
    """One MISSION_ITEM_INT's content (x / y degE7 in a global frame)."""

    frame: int
    command: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float


class CapturePlan(NamedTuple):
    items: list[PlanItem]
    grab_seq: int
    """The item during which the grab happens."""
    release_seq: int


def capture_plan(
    flavour: Flavour,
    object_ned_m: Vec3,
    drop_ned_m: Vec3,
    heading_rad: float = 0.0,
    cruise_alt_m: float = 1.5,
    hold_s: float = GRAB_WINDOW_S,
) -> CapturePlan:
    """The surface capture for ``flavour``, object and drop point in NED metres from home, for a
    vehicle that keeps ``heading_rad`` (rad from north): the grab waypoint puts the object at
    ``GRAB_POINT_M`` from the arm."""
    geo = Geo(flavour.home_lat_deg, flavour.home_lon_deg)

    def at(cmd: int, ned: Vec3, alt: float, p1: float = 0.0, p2: float = 0.0) -> PlanItem:
        lat, lon = geo.to_global(ned)
        return PlanItem(FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, (p1, p2, 0.0, 0.0), lat, lon, alt)

    def gripper(action: float) -> PlanItem:
        return PlanItem(FRAME_MISSION, DO_GRIPPER, (0.0, action, 0.0, 0.0), 0, 0, 0.0)

    over = (*grab_position(object_ned_m, heading_rad), object_ned_m[2])
    grab_alt_m = GRAB_POINT_M[2] - object_ned_m[2]
    items: list[PlanItem] = []
    if flavour.home_is_item_0:
        items.append(at(NAV_WAYPOINT, (0.0, 0.0, 0.0), 0.0))  # ArduPilot: item 0 is home
    items += [
        PlanItem(FRAME_GLOBAL_RELATIVE_ALT_INT, NAV_TAKEOFF, (0.0,) * 4, 0, 0, cruise_alt_m),
        at(NAV_WAYPOINT, over, cruise_alt_m),
        at(NAV_WAYPOINT, over, grab_alt_m, p1=GRAB_SETTLE_S),
    ]
    if flavour.carries_gripper:
        grab_seq = len(items)
        items.append(gripper(GRIPPER_ACTION_GRAB))
    else:
        grab_seq = len(items)
        hold = PlanItem(0, NAV_SCRIPT_TIME, (SCRIPT_GRAB, hold_s, 0.0, 0.0), 0, 0, 0.0)
        items.append(hold)
    items.append(at(NAV_WAYPOINT, over, cruise_alt_m))
    items.append(at(NAV_WAYPOINT, drop_ned_m, cruise_alt_m))
    items.append(at(NAV_WAYPOINT, drop_ned_m, 0.6, p1=0.5))
    release_seq = len(items)
    if flavour.carries_gripper:
        items.append(gripper(GRIPPER_ACTION_RELEASE))
    else:
        items.append(PlanItem(0, NAV_SCRIPT_TIME, (SCRIPT_RELEASE, 3.0, 0.0, 0.0), 0, 0, 0.0))
    # the release done, the arm parks as the vehicle descends
    items.append(at(NAV_WAYPOINT, drop_ned_m, cruise_alt_m, p1=RELEASE_SETTLE_S))
    items.append(at(NAV_LAND, drop_ned_m, 0.0))
    return CapturePlan(items, grab_seq, release_seq)


class CaptureItemsError(ValueError):
    """The mission the vehicle holds has no grab, or no release after it."""


def capture_items(items: list[PlanItem], flavour: Flavour) -> CapturePlan:
    """The grab and release items of a mission as the vehicle holds it (``download``), found
    by what they are, not by where ``capture_plan`` put them: a client may add items (MAVSDK's
    Mission Planner import adds its own home item on ArduPilot, QGroundControl a speed item).
    PX4: DO_GRIPPER grab, then DO_GRIPPER release; ArduPilot: NAV_SCRIPT_TIME with the grab's,
    then the release's command number. The first grab and the first release after it."""

    def step(item: PlanItem, action: float) -> bool:
        if flavour.carries_gripper:
            return item.command == DO_GRIPPER and item.params[1] == action
        script = SCRIPT_GRAB if action == GRIPPER_ACTION_GRAB else SCRIPT_RELEASE
        return item.command == NAV_SCRIPT_TIME and item.params[0] == script

    grab = next((i for i, it in enumerate(items) if step(it, GRIPPER_ACTION_GRAB)), None)
    if grab is None:
        raise CaptureItemsError(f"the vehicle's mission ({len(items)} items) has no grab item")
    release = next(
        (i for i in range(grab + 1, len(items)) if step(items[i], GRIPPER_ACTION_RELEASE)), None
    )
    if release is None:
        raise CaptureItemsError(f"the vehicle's mission has no release item after the grab {grab}")
    return CapturePlan(items, grab, release)


def item_messages(items: list[PlanItem], target: tuple[int, int]) -> list[Any]:
    """The plan as MISSION_ITEM_INT messages for ``target``."""
    return [
        mavlink2.MAVLink_mission_item_int_message(
            *target, seq, it.frame, it.command, int(seq == 0), 1, *it.params, it.x, it.y, it.z
        )
        for seq, it in enumerate(items)
    ]


def wpl_text(items: list[PlanItem]) -> str:
    """The plan as a QGC WPL 110 file (tab-separated, lat / lon in degrees)."""
    lines = ["QGC WPL 110"]
    for seq, it in enumerate(items):
        lat, lon = (it.x * 1e-7, it.y * 1e-7) if it.frame != FRAME_MISSION else (0.0, 0.0)
        frame = 3 if it.frame == FRAME_GLOBAL_RELATIVE_ALT_INT else it.frame
        fields = [seq, int(seq == 0), frame, it.command, *it.params, f"{lat:.7f}", f"{lon:.7f}"]
        lines.append("\t".join(str(f) for f in [*fields, it.z, 1]))
    return "\n".join(lines) + "\n"


class UploadError(RuntimeError):
    """The vehicle refused the plan or stopped answering."""


def upload(
    link: Any,
    target: tuple[int, int],
    items: list[PlanItem],
    timeout_s: float = 10.0,
) -> None:
    """Upload ``items`` over a pymavlink link like a ground station: MISSION_COUNT, then each
    requested item, until MISSION_ACK; the count is re-sent while nothing is requested."""
    msgs = item_messages(items, target)
    link.mav.send(mavlink2.MAVLink_mission_count_message(*target, len(msgs), 0))
    end = time.monotonic() + timeout_s
    last = time.monotonic()
    while time.monotonic() < end:
        msg = link.recv_match(
            type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
            blocking=True,
            timeout=0.2,
        )
        if msg is None:
            if time.monotonic() - last > 1.0:
                link.mav.send(mavlink2.MAVLink_mission_count_message(*target, len(msgs), 0))
                last = time.monotonic()
            continue
        if (msg.target_system, msg.target_component) != (link.mav.srcSystem, link.mav.srcComponent):
            continue
        last = time.monotonic()
        if msg.get_type() == "MISSION_ACK":
            if msg.type != 0:
                raise UploadError(f"vehicle refused the mission: MAV_MISSION_RESULT {msg.type}")
            return
        if not 0 <= msg.seq < len(msgs):
            raise UploadError(f"vehicle asked for item {msg.seq} of {len(msgs)}")
        link.mav.send(msgs[msg.seq])
    raise UploadError("no MISSION_ACK from the vehicle")


def download(link: Any, target: tuple[int, int], timeout_s: float = 10.0) -> list[PlanItem]:
    """The vehicle's mission over a pymavlink link, as a ground station reads it back:
    MISSION_REQUEST_LIST, then MISSION_REQUEST_INT for each item (re-asked while unanswered),
    then MISSION_ACK. Global frames come back as the _INT frame (x / y degE7)."""
    me = (link.mav.srcSystem, link.mav.srcComponent)

    def answer(kind: str, ask: Callable[[], None], seq: int = -1) -> Any:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            ask()
            msg = link.recv_match(type=kind, blocking=True, timeout=0.5)
            if msg is None or (msg.target_system, msg.target_component) != me:
                continue
            if seq < 0 or msg.seq == seq:
                return msg
        raise UploadError(f"no {kind} from the vehicle")

    count = answer(
        "MISSION_COUNT",
        lambda: link.mav.send(mavlink2.MAVLink_mission_request_list_message(*target, 0)),
    ).count
    items: list[PlanItem] = []
    for seq in range(count):
        request = mavlink2.MAVLink_mission_request_int_message(*target, seq, 0)
        msg = answer("MISSION_ITEM_INT", partial(link.mav.send, request), seq)
        frame = FRAME_GLOBAL_RELATIVE_ALT_INT if msg.frame == 3 else msg.frame
        params = (msg.param1, msg.param2, msg.param3, msg.param4)
        items.append(PlanItem(frame, msg.command, params, msg.x, msg.y, msg.z))
    link.mav.send(mavlink2.MAVLink_mission_ack_message(*target, 0, 0))
    return items
