"""Capture missions as a ground station plans them, in standard MAVLink items only.

``capture_plan`` lays out the MBZIRC-style surface capture: take off, fly above the object,
descend over it, the payload step, climb, fly to the drop point, release, land. The payload step
depends on the autopilot (docs/missions.md): on PX4 a DO_GRIPPER item, which the navigator sends
to the components and waits for; on ArduPilot, whose DO_GRIPPER drives only its own gripper, a
NAV_SCRIPT_TIME hold whose timeout bounds the wait, with the grab commanded by the companion-side
script when the vehicle reaches it (``sitl_scripts.capture_mission``).

The same plan goes out as MISSION_ITEM_INT messages, as a QGC WPL 110 file (MAVProxy's
``wp load``, Mission Planner) or as MAVSDK MissionRaw items.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import common as mavlink2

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
GRIPPER_RELEASE, GRIPPER_GRAB = 0.0, 1.0
SCRIPT_CAPTURE = 1.0
"""NAV_SCRIPT_TIME param 1 (the script's command number) that names the capture hold."""
Vec3 = tuple[float, float, float]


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
    cruise_alt_m: float = 3.0,
    grab_alt_m: float = 0.30,
    hold_s: float = 12.0,
) -> CapturePlan:
    """The surface capture for ``flavour``, object and drop point in NED metres from home."""
    geo = Geo(flavour.home_lat_deg, flavour.home_lon_deg)

    def at(cmd: int, ned: Vec3, alt: float, p1: float = 0.0, p2: float = 0.0) -> PlanItem:
        lat, lon = geo.to_global(ned)
        return PlanItem(FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, (p1, p2, 0.0, 0.0), lat, lon, alt)

    def gripper(action: float) -> PlanItem:
        return PlanItem(FRAME_MISSION, DO_GRIPPER, (0.0, action, 0.0, 0.0), 0, 0, 0.0)

    items: list[PlanItem] = []
    if flavour.home_is_item_0:
        items.append(at(NAV_WAYPOINT, (0.0, 0.0, 0.0), 0.0))  # ArduPilot: item 0 is home
    items += [
        PlanItem(FRAME_GLOBAL_RELATIVE_ALT_INT, NAV_TAKEOFF, (0.0,) * 4, 0, 0, cruise_alt_m),
        at(NAV_WAYPOINT, object_ned_m, cruise_alt_m),
        at(NAV_WAYPOINT, object_ned_m, grab_alt_m, p1=1.0),
    ]
    if flavour.name == "px4":
        grab_seq = len(items)
        items.append(gripper(GRIPPER_GRAB))
    else:
        grab_seq = len(items)
        hold = PlanItem(0, NAV_SCRIPT_TIME, (SCRIPT_CAPTURE, hold_s, 0.0, 0.0), 0, 0, 0.0)
        items.append(hold)
    items.append(at(NAV_WAYPOINT, object_ned_m, cruise_alt_m))
    items.append(at(NAV_WAYPOINT, drop_ned_m, cruise_alt_m))
    items.append(at(NAV_WAYPOINT, drop_ned_m, 1.0, p1=1.0))
    release_seq = len(items)
    if flavour.name == "px4":
        items.append(gripper(GRIPPER_RELEASE))
    else:
        items.append(PlanItem(0, NAV_SCRIPT_TIME, (SCRIPT_CAPTURE + 1, 3.0, 0.0, 0.0), 0, 0, 0.0))
    items.append(at(NAV_LAND, drop_ned_m, 0.0))
    return CapturePlan(items, grab_seq, release_seq)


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
    drop: Callable[[int], bool] = lambda _seq: False,
) -> None:
    """Upload ``items`` over a pymavlink link like a ground station: MISSION_COUNT, then each
    requested item, until MISSION_ACK; the count is re-sent while nothing is requested.
    ``drop(seq)`` True loses that item's first send (to test the vehicle's re-request)."""
    msgs = item_messages(items, target)
    link.mav.send(mavlink2.MAVLink_mission_count_message(*target, len(msgs), 0))
    end = time.monotonic() + timeout_s
    last = time.monotonic()
    dropped: set[int] = set()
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
        if drop(msg.seq) and msg.seq not in dropped:
            dropped.add(msg.seq)
            continue
        link.mav.send(msgs[msg.seq])
    raise UploadError("no MISSION_ACK from the vehicle")
