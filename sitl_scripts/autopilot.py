"""What the simulated vehicle mimics of ArduPilot (Copter) and of PX4: modes, mission items, and
how a payload item in a mission reaches a component. docs/missions.md cites the sources.

- ArduPilot: HEARTBEAT autopilot 3; copter modes by number (GUIDED 4, AUTO 3, LAND 9, ...);
  mission item 0 is home and the mission runs from item 1; DO commands run without holding up the
  next NAV command; DO_GRIPPER drives the autopilot's own AP_Gripper and goes to no component;
  NAV_SCRIPT_TIME holds position until a Lua script says done or its timeout (param 2, s) runs
  out (no script here: the timeout); DO_SEND_SCRIPT_MESSAGE is queued for Lua (none here: dropped);
  unknown MAV_CMDs in an upload get MAV_MISSION_UNSUPPORTED.
- PX4: HEARTBEAT autopilot 12; custom_mode = main_mode << 16 | sub_mode << 24 (AUTO.MISSION,
  AUTO.LOITER, AUTO.LAND, AUTO.TAKEOFF, POSCTL); the mission runs from item 0; the navigator
  publishes the DO items it does not fly as vehicle commands to component 0, which the MAVLink
  module sends out as COMMAND_LONG; DO_GRIPPER / DO_WINCH hold the mission until an ACCEPTED
  COMMAND_ACK comes back or ``payload_timeout_s`` passes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from payload_ctrl.vectors import Vec3
from sitl_scripts.flight import Quadcopter
from sitl_scripts.mission_protocol import (
    GLOBAL_FRAMES,
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_ERROR,
    MAV_MISSION_UNSUPPORTED,
    Item,
)

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12

NAV_WAYPOINT = 16
NAV_LOITER_UNLIM = 17
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
NAV_DELAY = 93
CONDITION_DELAY = 112
DO_SET_MODE = 176
DO_JUMP = 177
DO_CHANGE_SPEED = 178
DO_SET_ROI_LOCATION = 195
DO_SET_ROI = 201
DO_GRIPPER = 211
DO_SEND_SCRIPT_MESSAGE = 217
DO_SET_ACTUATOR = 187
DO_WINCH = 42600
NAV_SCRIPT_TIME = 42702
NAV_COMMANDS = frozenset(
    {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND,
     NAV_TAKEOFF, NAV_DELAY, NAV_SCRIPT_TIME}
)  # fmt: skip


@dataclass(frozen=True)
class Flavour:
    """One autopilot's conventions."""

    name: str
    autopilot_type: int
    modes: dict[str, int]
    """Mode name -> HEARTBEAT custom_mode."""
    hold_mode: str
    mission_mode: str
    land_mode: str
    takeoff_mode: str
    mission_commands: frozenset[int]
    """MAV_CMD numbers an upload accepts."""
    to_components: frozenset[int]
    """Mission DO items sent on to components as COMMAND_LONG (target component 0)."""
    waits_for_ack: frozenset[int]
    """Of those, the ones that hold the mission until an ACCEPTED ACK (or the timeout)."""
    home_is_item_0: bool
    home_lat_deg: float
    home_lon_deg: float
    home_alt_m: float

    @property
    def carries_gripper(self) -> bool:
        """Whether a mission's DO_GRIPPER reaches the arm and holds the mission for its answer
        (PX4's navigator); else the plan holds in NAV_SCRIPT_TIME and a companion script
        commands the arm (ArduPilot keeps DO_GRIPPER to its own AP_Gripper)."""
        return DO_GRIPPER in self.waits_for_ack

    def mode_name(self, custom_mode: int) -> str | None:
        return next((n for n, v in self.modes.items() if v == custom_mode), None)


def px4_mode(main: int, sub: int = 0) -> int:
    """PX4's HEARTBEAT custom_mode: main mode in byte 2, sub mode in byte 3."""
    return (main << 16) | (sub << 24)


ARDUPILOT = Flavour(
    name="ardupilot",
    autopilot_type=MAV_AUTOPILOT_ARDUPILOTMEGA,
    modes={"STABILIZE": 0, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9},
    hold_mode="GUIDED",
    mission_mode="AUTO",
    land_mode="LAND",
    takeoff_mode="GUIDED",
    mission_commands=frozenset(
        {
            NAV_WAYPOINT,
            NAV_LOITER_UNLIM,
            18,
            NAV_LOITER_TIME,
            NAV_RETURN_TO_LAUNCH,
            NAV_LAND,
            NAV_TAKEOFF,
            82,
            92,
            NAV_DELAY,
            CONDITION_DELAY,
            114,
            115,
            DO_SET_MODE,
            DO_JUMP,
            DO_CHANGE_SPEED,
            183,
            184,
            DO_SET_ROI_LOCATION,
            DO_SET_ROI,
            203,
            205,
            206,
            DO_GRIPPER,
            DO_SEND_SCRIPT_MESSAGE,
            DO_WINCH,
            NAV_SCRIPT_TIME,
        }
    ),
    to_components=frozenset(),
    waits_for_ack=frozenset(),
    home_is_item_0=True,
    home_lat_deg=-35.363262,
    home_lon_deg=149.165237,
    home_alt_m=584.0,
)

PX4 = Flavour(
    name="px4",
    autopilot_type=MAV_AUTOPILOT_PX4,
    modes={
        "POSCTL": px4_mode(3),
        "OFFBOARD": px4_mode(6),
        "TAKEOFF": px4_mode(4, 2),
        "LOITER": px4_mode(4, 3),
        "MISSION": px4_mode(4, 4),
        "RTL": px4_mode(4, 5),
        "LAND": px4_mode(4, 6),
    },
    hold_mode="LOITER",
    mission_mode="MISSION",
    land_mode="LAND",
    takeoff_mode="TAKEOFF",
    mission_commands=frozenset(
        {
            NAV_WAYPOINT,
            NAV_LOITER_UNLIM,
            NAV_LOITER_TIME,
            NAV_RETURN_TO_LAUNCH,
            NAV_LAND,
            NAV_TAKEOFF,
            31,
            80,
            NAV_DELAY,
            CONDITION_DELAY,
            114,
            DO_JUMP,
            DO_CHANGE_SPEED,
            179,
            DO_SET_ACTUATOR,
            189,
            DO_SET_ROI_LOCATION,
            197,
            DO_SET_ROI,
            203,
            204,
            205,
            206,
            DO_GRIPPER,
            214,
            1000,
            1001,
            2000,
            2001,
            2003,
            2500,
            2501,
            3000,
            DO_WINCH,
            4501,
        }
    ),
    to_components=frozenset({DO_GRIPPER, DO_WINCH, DO_SET_ROI_LOCATION, DO_SET_ACTUATOR, 205}),
    waits_for_ack=frozenset({DO_GRIPPER, DO_WINCH}),
    home_is_item_0=False,
    home_lat_deg=47.397742,
    home_lon_deg=8.545594,
    home_alt_m=488.0,
)

FLAVOURS = {f.name: f for f in (ARDUPILOT, PX4)}
EARTH_RADIUS_M = 6_378_137.0


@dataclass(frozen=True)
class Geo:
    """Flat-earth conversion between degE7 / relative altitude and NED metres around home."""

    lat_deg: float
    lon_deg: float

    def to_ned(self, lat_e7: int, lon_e7: int, rel_alt_m: float) -> Vec3:
        north = math.radians(lat_e7 * 1e-7 - self.lat_deg) * EARTH_RADIUS_M
        east = (
            math.radians(lon_e7 * 1e-7 - self.lon_deg)
            * EARTH_RADIUS_M
            * math.cos(math.radians(self.lat_deg))
        )
        return (north, east, -rel_alt_m)

    def to_global(self, ned: Vec3) -> tuple[int, int]:
        """(lat, lon) in degE7 of a NED point (m)."""
        lat = self.lat_deg + math.degrees(ned[0] / EARTH_RADIUS_M)
        lon = self.lon_deg + math.degrees(
            ned[1] / (EARTH_RADIUS_M * math.cos(math.radians(self.lat_deg)))
        )
        return (round(lat * 1e7), round(lon * 1e7))


def item_check(flavour: Flavour) -> Callable[[Item], int]:
    """The flavour's verdict on an uploaded item (the MAV_MISSION_RESULT it sends)."""

    def check(item: Item) -> int:
        if item.command not in flavour.mission_commands:
            return MAV_MISSION_UNSUPPORTED
        if item.command in NAV_COMMANDS - {NAV_DELAY, NAV_SCRIPT_TIME, NAV_RETURN_TO_LAUNCH}:
            if item.frame not in GLOBAL_FRAMES:
                return 2  # MAV_MISSION_UNSUPPORTED_FRAME
            if not (-90e7 <= item.x <= 90e7 and -180e7 <= item.y <= 180e7):
                return MAV_MISSION_ERROR
        return MAV_MISSION_ACCEPTED

    return check


def missing_takeoff(flavour: Flavour, items: list[Item]) -> bool:
    """Whether ArduPilot Copter refuses AUTO from the ground for ``items``: armed and landed,
    its first NAV command after home must be a take-off ("Auto: Missing Takeoff Cmd",
    ``ModeAuto::init`` in ArduCopter/mode_auto.cpp, ``AP_Mission::starts_with_takeoff_cmd``).
    PX4 takes off to the first waypoint by itself (MIS_TAKEOFF_REQ 0)."""
    if not flavour.home_is_item_0:
        return False
    first_nav = next((i for i in items[1:] if i.command in NAV_COMMANDS), None)
    return first_nav is None or first_nav.command != NAV_TAKEOFF


Send = Callable[[Any], None]


@dataclass
class MissionRunner:
    """Flies the stored mission in the flavour's way; ``step`` at the vehicle's rate.

    ``send`` gets what the autopilot emits (COMMAND_LONG to components, MISSION_ITEM_REACHED,
    MISSION_CURRENT, STATUSTEXT). ``sysid`` addresses the forwarded commands.
    """

    flavour: Flavour
    quad: Quadcopter
    geo: Geo
    items: Callable[[], list[Item]]
    send: Send
    sysid: int = 1
    acceptance_m: float = 0.3
    payload_timeout_s: float = 5.0
    running: bool = False
    finished: bool = False
    current: int = 0
    _reached_s: float | None = None
    _started_s: float = 0.0
    _waiting_ack: int | None = None
    _ack_ok: bool = False
    log: list[str] = field(default_factory=list)

    @property
    def first_item(self) -> int:
        return 1 if self.flavour.home_is_item_0 else 0

    def start(self, now: float, seq: int | None = None) -> None:
        """Run from ``seq`` (default: the current item, or the first one)."""
        start = self.current if seq is None else seq
        self.running, self.finished = True, False
        self._begin(now, max(self.first_item, start))

    def set_current(self, now: float, seq: int) -> None:
        """Jump to ``seq`` (MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT)."""
        if self.running:
            self._begin(now, seq)
        else:
            self.current = seq

    def on_command_ack(self, msg: Any) -> None:
        """A COMMAND_ACK addressed to the autopilot: ends a payload item's wait when ACCEPTED."""
        if self._waiting_ack is not None and msg.command == self._waiting_ack and msg.result == 0:
            self._ack_ok = True

    def step(self, now: float) -> None:
        if not self.running or self.finished:
            return
        items = self.items()
        if self.current >= len(items):
            self._finish("mission complete")
            return
        item = items[self.current]
        if self._item_done(now, item):
            self.send(mavlink2.MAVLink_mission_item_reached_message(item.seq))
            self._begin(now, self.current + 1)

    # ----------------------------------------------------------------- items

    def _begin(self, now: float, seq: int) -> None:
        items = self.items()
        self._reached_s, self._started_s = None, now
        self._waiting_ack, self._ack_ok = None, False
        while seq < len(items):
            item = items[seq]
            self.current = seq
            if item.command in NAV_COMMANDS:
                self._fly_to(item)
                break
            if item.command in self.flavour.waits_for_ack:
                self._do(item)
                self._waiting_ack = item.command
                break
            self._do(item)  # instant DO items; ArduPilot runs them all without waiting
            seq += 1
        else:
            self.current = len(items)
        self.send(mavlink2.MAVLink_mission_current_message(self.current, len(items)))

    def _fly_to(self, item: Item) -> None:
        quad = self.quad
        cmd = item.command
        here = quad.position_m
        if cmd in (NAV_DELAY, NAV_SCRIPT_TIME, NAV_LOITER_UNLIM) and item.x == item.y == 0:
            quad.hold_here()
            return
        if cmd == NAV_RETURN_TO_LAUNCH:
            quad.setpoint_m, quad.descent_m_s = (0.0, 0.0, here[2]), None
            return
        north, east, down = self.geo.to_ned(item.x, item.y, item.z)
        if item.x == 0 and item.y == 0:  # no position: the current one
            north, east = here[0], here[1]
        if cmd == NAV_TAKEOFF:
            quad.setpoint_m, quad.descent_m_s = (here[0], here[1], down), None
        elif cmd == NAV_LAND:
            quad.setpoint_m, quad.descent_m_s = (north, east, 0.0), 0.5
        else:
            quad.setpoint_m, quad.descent_m_s = (north, east, down), None

    def _item_done(self, now: float, item: Item) -> bool:
        cmd = item.command
        if cmd not in NAV_COMMANDS:
            if self._waiting_ack is None:
                return True
            if self._ack_ok:
                return True
            if now - self._started_s > self.payload_timeout_s:
                self._text(f"payload item {item.seq}: no ACCEPTED within the timeout, going on")
                return True
            return False
        quad = self.quad
        if cmd == NAV_LAND:
            return quad.landed
        if cmd == NAV_LOITER_UNLIM:
            return False
        if cmd == NAV_SCRIPT_TIME:
            timeout = item.params[1]
            return timeout > 0 and now - self._started_s >= timeout
        if cmd == NAV_DELAY:
            return now - self._started_s >= max(0.0, item.params[0])
        sp = quad.setpoint_m
        assert sp is not None
        if self._reached_s is None:
            radius = item.params[1] if cmd == NAV_WAYPOINT and item.params[1] > 0 else 0.0
            if quad.distance_to(sp) <= max(radius, self.acceptance_m):
                self._reached_s = now
            else:
                return False
        hold = item.params[0] if cmd in (NAV_WAYPOINT, NAV_LOITER_TIME) else 0.0
        return now - self._reached_s >= hold

    def _do(self, item: Item) -> None:
        cmd, p = item.command, item.params
        if cmd in self.flavour.to_components:
            self.send(
                mavlink2.MAVLink_command_long_message(
                    self.sysid, 0, cmd, 0, *p, float(item.x), float(item.y), item.z
                )
            )
            return
        if cmd == DO_GRIPPER:  # ArduPilot: AP_Gripper, the autopilot's own servo or EPM
            self._text("Gripper Grabbed" if p[1] == 1 else "Gripper Released")
        elif cmd == DO_SEND_SCRIPT_MESSAGE:
            self.log.append(f"script message {p[0]:g} for Lua, no script running: dropped")
        else:
            self.log.append(f"item {item.seq}: command {cmd} taken but not simulated")

    def _finish(self, text: str) -> None:
        self.finished = True
        if not self.quad.landed:
            self.quad.hold_here()
        self._text(text)

    def _text(self, text: str) -> None:
        self.log.append(text)
        self.send(mavlink2.MAVLink_statustext_message(6, text.encode()[:50]))
