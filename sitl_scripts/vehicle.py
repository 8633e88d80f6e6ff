"""A simulated vehicle that flies: a MAVLink stand-in for the autopilot (a test fixture).

A quadcopter (``sitl_scripts.flight``: the chosen autopilot's attitude shaping and position
gains, motor lag, Dryden gusts) in seeded wind, with a hover sway on top of its attitude, flown
in the modes of the chosen autopilot (``--autopilot ardupilot|px4``, see
``sitl_scripts.autopilot``): arming, take-off, hold, missions, land. In the hold mode (GUIDED /
OFFBOARD-style) it flies to a SET_POSITION_TARGET_LOCAL_NED's position, with its velocity and
acceleration as feed-forward, as a companion steering the hover sends it. It sends HEARTBEAT
(1 Hz), ATTITUDE and ATTITUDE_QUATERNION (50 Hz, vibration noise added), LOCAL_POSITION_NED (10 Hz),
GLOBAL_POSITION_INT (5 Hz), EXTENDED_SYS_STATE and MISSION_CURRENT (1 Hz, and on change),
MISSION_ITEM_REACHED; SET_MESSAGE_INTERVAL sets the rates.
It serves the mission protocol (``sitl_scripts.mission_protocol``) and MAV_CMD_MISSION_START.

Like ArduPilot it routes: every message it hears on one link that it can check (a message of the
common dialect) and that is not for it alone goes out on the others; messages it cannot check (a
private dialect's) are dropped and counted.

By default it starts hovering at 1.5 m in the hold mode (its HEARTBEAT says armed only with
``--armed``, as the hovering stand-in did); ``--start ground`` starts it disarmed on the ground
for a mission, its HEARTBEAT then following the arming.

Run: ``python -m sitl_scripts.vehicle --link udpout:127.0.0.1:14560 --link udpin:0.0.0.0:14550``.
"""

from __future__ import annotations

import argparse
import math
import os
import random
import sys
import time
from dataclasses import dataclass, field
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from payload_ctrl.estimation.angles import euler_rates_to_body_rates, euler_to_quaternion
from payload_ctrl.estimation.synthetic import Sway
from payload_ctrl.tools.stopping import stop_on_signals
from sitl_scripts.autopilot import (
    ARDUPILOT,
    FLAVOURS,
    NAV_LAND,
    Flavour,
    Geo,
    MissionRunner,
    item_check,
    missing_takeoff,
)
from sitl_scripts.flight import HOLD_GAINS, Quadcopter, Wind
from sitl_scripts.mission_protocol import MissionServer
from sitl_scripts.steering import position_target

MAV_TYPE_QUADROTOR = 2
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_DO_SET_MISSION_CURRENT = 224
MAV_CMD_MISSION_START = 300
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_GET_HOME_POSITION = 410
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
DEFAULT_ATTITUDE_HZ = 50.0
DEFAULT_POSITION_HZ = 10.0
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
FORCE_DISARM = 21196.0
MSG_AUTOPILOT_VERSION = 148
MSG_HOME_POSITION = 242
CAPABILITIES = 4 | 8 | 64 | 128 | 256 | 8192
"""AUTOPILOT_VERSION capabilities: MISSION_INT, COMMAND_INT, SET_ATTITUDE_TARGET,
SET_POSITION_TARGET_LOCAL_NED and _GLOBAL_INT, MAVLINK2 (the vehicle has no parameters, so no
parameter-encoding bit)."""

STREAMS = {
    30: ("attitude_hz", DEFAULT_ATTITUDE_HZ, 200.0),
    31: ("attitude_hz", DEFAULT_ATTITUDE_HZ, 200.0),
    32: ("position_hz", DEFAULT_POSITION_HZ, 50.0),
    33: ("global_hz", 5.0, 50.0),
    42: ("mission_current_hz", 1.0, 10.0),
    245: ("extended_hz", 1.0, 10.0),
}
"""Message id -> (rate field, default Hz, most Hz); ATTITUDE and ATTITUDE_QUATERNION share one."""
MISSION_MESSAGES = frozenset(
    {"MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST_LIST",
     "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
     "MISSION_ACK", "MISSION_WRITE_PARTIAL_LIST"}
)  # fmt: skip

HEADING_RAD = 0.3
"""The heading the simulated vehicle keeps (rad from north): it does not yaw in flight."""


@dataclass
class VehicleSim:
    """The vehicle's flight, modes, mission and the messages it sends, stepped with time
    (sans-I/O). ``t`` is the vehicle's own clock (s since boot), which goes into ``time_boot_ms``.
    """

    seed: int = 1
    sway: Sway = field(default_factory=lambda: Sway(yaw_rate_rad_s=0.0, yaw0_rad=HEADING_RAD))
    lean_rad: tuple[float, float] = (0.0, 0.0)
    """A steady roll and pitch (rad) on top of the flight's attitude and the sway."""
    attitude_hz: float = DEFAULT_ATTITUDE_HZ
    """ATTITUDE and ATTITUDE_QUATERNION rate (Hz); 0 = not sent."""
    position_hz: float = DEFAULT_POSITION_HZ
    """LOCAL_POSITION_NED rate (Hz); 0 = not sent."""
    global_hz: float = 5.0
    mission_current_hz: float = 1.0
    extended_hz: float = 1.0
    vibration_rad: float = 0.01
    noise_rad: float = 0.002
    home_ned_m: tuple[float, float, float] = (0.0, 0.0, -1.5)
    """Where it hovers when it starts in the air."""
    flavour: Flavour = ARDUPILOT
    airborne: bool = True
    armed: bool = False
    """Started in the air: whether HEARTBEAT says armed (MAV_MODE_FLAG_SAFETY_ARMED), as the
    hovering stand-in always did; started on the ground, HEARTBEAT follows the arming."""
    wind: Wind | None = None
    """Default: calm (the hovering stand-in's attitude is then its sway alone, as it always was)."""
    sysid: int = 1
    payload_timeout_s: float = 5.0
    now: float = 0.0
    mode: str = ""
    quad: Quadcopter = field(init=False)
    mission: MissionServer = field(init=False)
    runner: MissionRunner = field(init=False)
    geo: Geo = field(init=False)
    outbox: list[Any] = field(default_factory=list)
    """Messages emitted between steps (mission events), sent on every link."""
    _rng: random.Random = field(init=False)
    _next: dict[str, float] = field(init=False)
    _physics_t: float = 0.0
    _rtl: bool = False

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)
        self._next = dict.fromkeys(
            ("heartbeat", "attitude", "position", "global", "mission", "extended"), 0.0
        )
        fl = self.flavour
        self.geo = Geo(fl.home_lat_deg, fl.home_lon_deg)
        wind = self.wind or Wind(seed=self.seed)
        self.quad = Quadcopter(wind=wind, yaw_rad=self.sway.yaw0_rad, gains=HOLD_GAINS[fl.name])
        if self.airborne:
            self.quad.position_m = self.home_ned_m
            self.quad.armed, self.quad.landed = True, False
            self.quad.trim_for_wind()
            self.quad.hold_here()
        self.mode = fl.hold_mode
        self.mission = MissionServer(item_check(fl), on_change=self._mission_changed)
        self.runner = MissionRunner(
            fl, self.quad, self.geo, lambda: self.mission.items, self.outbox.append,
            sysid=self.sysid, payload_timeout_s=self.payload_timeout_s,
        )  # fmt: skip

    # ------------------------------------------------------------------ truth

    def attitude_at(
        self, t: float
    ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The true (roll, pitch, yaw) (rad) and Euler rates (rad/s) at ``t``: the flight's
        attitude with the hover sway on top (call after ``step(t)``)."""
        (sr, sp, sy), (dsr, dsp, dsy) = self.sway.at(t)
        q = self.quad
        yaw = sy + q.yaw_rad - self.sway.yaw0_rad
        rates = q.rates_rad_s
        lean_roll, lean_pitch = self.lean_rad
        angles = (q.roll_rad + sr + lean_roll, q.pitch_rad + sp + lean_pitch, yaw)
        return angles, (rates[0] + dsr, rates[1] + dsp, dsy)

    def position_at(self, t: float) -> tuple[float, float, float]:
        """The true position (m, NED) after ``step(t)``."""
        return self.quad.position_m

    # ------------------------------------------------------------------ time

    def step(self, t: float) -> list[mavlink2.MAVLink_message]:
        """Advance to vehicle time ``t`` (s); the messages due (streams and mission events)."""
        self.now = t
        while self._physics_t + 0.01 <= t:
            self._physics_t += 0.01
            self.quad.step(0.01)
        self._after_flight(t)
        self.runner.step(t)
        out: list[mavlink2.MAVLink_message] = self.outbox[:]
        self.outbox.clear()
        out += self.mission.poll(t)
        out += self._texts()
        out += self._streams(t)
        return out

    def _after_flight(self, t: float) -> None:
        q, fl = self.quad, self.flavour
        home_near = math.hypot(q.position_m[0], q.position_m[1]) < 0.3
        if self._rtl and not q.landed and q.descent_m_s is None and home_near:
            q.setpoint_m, q.descent_m_s = (0.0, 0.0, 0.0), 0.5
        landing_item = (
            self.mode == fl.mission_mode
            and self.runner.running
            and self.runner.current < len(self.mission.items)
            and self.mission.items[self.runner.current].command == NAV_LAND
        )
        if q.armed and q.landed and (self.mode == fl.land_mode or landing_item or self._rtl):
            q.armed, self._rtl = False, False
            self.outbox.append(self._text("Disarmed after landing"))
        taking_off = self.mode == fl.takeoff_mode and fl.takeoff_mode != fl.hold_mode
        if taking_off and q.setpoint_m and q.distance_to(q.setpoint_m) < 0.3:
            self.mode = fl.hold_mode

    def _streams(self, t: float) -> list[mavlink2.MAVLink_message]:
        out: list[mavlink2.MAVLink_message] = []
        boot_ms = int(t * 1000)
        nxt = self._next
        q = self.quad
        if t >= nxt["heartbeat"]:
            nxt["heartbeat"] = t + 1.0
            out.append(self.heartbeat())
        if self.attitude_hz > 0.0 and t >= nxt["attitude"]:
            nxt["attitude"] = t + 1.0 / self.attitude_hz
            (roll, pitch, yaw), (droll, dpitch, dyaw) = self.attitude_at(t)
            vib = self.vibration_rad * math.sin(2 * math.pi * 37.0 * t)
            roll_m = roll + vib + self._rng.gauss(0.0, self.noise_rad)
            pitch_m = pitch - vib + self._rng.gauss(0.0, self.noise_rad)
            p, qr, r = euler_rates_to_body_rates(roll, pitch, droll, dpitch, dyaw)
            out.append(mavlink2.MAVLink_attitude_message(boot_ms, roll_m, pitch_m, yaw, p, qr, r))
            w, x, y, z = euler_to_quaternion(roll_m, pitch_m, yaw)
            out.append(
                mavlink2.MAVLink_attitude_quaternion_message(
                    boot_ms, w, x, y, z, p, qr, r, [0.0, 0.0, 0.0, 0.0]
                )
            )
        x, y, z = q.position_m
        vx, vy, vz = q.velocity_m_s
        if self.position_hz > 0.0 and t >= nxt["position"]:
            nxt["position"] = t + 1.0 / self.position_hz
            out.append(mavlink2.MAVLink_local_position_ned_message(boot_ms, x, y, z, vx, vy, vz))
        if self.global_hz > 0.0 and t >= nxt["global"]:
            nxt["global"] = t + 1.0 / self.global_hz
            lat, lon = self.geo.to_global(q.position_m)
            alt_mm = round((self.flavour.home_alt_m - z) * 1000)
            hdg = round(math.degrees(q.yaw_rad) % 360.0 * 100)
            out.append(
                mavlink2.MAVLink_global_position_int_message(
                    boot_ms,
                    lat,
                    lon,
                    alt_mm,
                    round(-z * 1000),
                    round(vx * 100),
                    round(vy * 100),
                    round(vz * 100),
                    hdg,
                )
            )
        if self.extended_hz > 0.0 and t >= nxt["extended"]:
            nxt["extended"] = t + 1.0 / self.extended_hz
            out.append(mavlink2.MAVLink_extended_sys_state_message(0, self.landed_state()))
        if self.mission_current_hz > 0.0 and t >= nxt["mission"]:
            nxt["mission"] = t + 1.0 / self.mission_current_hz
            out.append(self._mission_current())
        return out

    # ------------------------------------------------------------------ state

    def heartbeat(self) -> mavlink2.MAVLink_message:
        armed = self.armed if self.airborne else self.quad.armed
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        return mavlink2.MAVLink_heartbeat_message(
            MAV_TYPE_QUADROTOR,
            self.flavour.autopilot_type,
            base,
            self.flavour.modes[self.mode],
            MAV_STATE_ACTIVE if armed or self.airborne else MAV_STATE_STANDBY,
            3,
        )

    def landed_state(self) -> int:
        """MAV_LANDED_STATE: 1 on ground, 2 in air, 3 taking off, 4 landing."""
        q = self.quad
        if q.landed:
            return 1
        if q.descent_m_s is not None:
            return 4
        if q.setpoint_m is not None and q.setpoint_m[2] < q.position_m[2] - 0.3:
            return 3
        return 2

    def set_mode(self, name: str) -> bool:
        """Enter mode ``name`` (the flavour's names); False when refused."""
        fl, q = self.flavour, self.quad
        if name not in fl.modes:
            return False
        if name == fl.mission_mode:
            if len(self.mission.items) <= self.runner.first_item:
                return False
            if q.armed and q.landed and missing_takeoff(fl, self.mission.items):
                self.outbox.append(self._text("Auto: Missing Takeoff Cmd", 2))
                return False
            self.mode = name
            self.runner.start(self.now)
            return True
        self.runner.running = False
        self._rtl = name == "RTL"
        if name == fl.land_mode:
            q.setpoint_m, q.descent_m_s = (q.position_m[0], q.position_m[1], 0.0), 0.5
        elif name == "RTL":
            q.setpoint_m, q.descent_m_s = (0.0, 0.0, min(q.position_m[2], -2.0)), None
        elif name == "TAKEOFF" and fl.name == "px4":
            q.setpoint_m, q.descent_m_s = (q.position_m[0], q.position_m[1], -2.5), None
        elif not q.landed:
            q.hold_here()
        self.mode = name
        return True

    def position_target(self, msg: Any) -> bool:
        """SET_POSITION_TARGET_LOCAL_NED in the hold mode (ArduPilot GUIDED's
        ``set_destination`` with a velocity: ``mode_guided.cpp``; PX4's offboard trajectory
        setpoint): fly to its position (MAV_FRAME_LOCAL_NED; position bits of type_mask clear)
        with its velocity and acceleration as feed-forward (``Quadcopter.steer_to``).
        False (ignored) in another mode, another frame, or with no finite position."""
        target = position_target(msg)
        if self.mode != self.flavour.hold_mode or self.quad.landed or target is None:
            return False
        self.quad.steer_to(*target)
        return True

    def _mission_changed(self, jump: bool) -> None:
        """A set current item jumps there; a new plan (an upload, a partial write, a clear)
        leaves a running mission at its item, as ArduPilot's AUTO goes on with the new items."""
        if jump or not self.runner.running:
            self.runner.set_current(self.now, self.mission.current)
        else:
            self.mission.current = min(self.runner.current, max(0, len(self.mission.items) - 1))

    def _mission_current(self) -> mavlink2.MAVLink_message:
        seq = self.runner.current if self.runner.running else self.mission.current
        return mavlink2.MAVLink_mission_current_message(seq, len(self.mission.items))

    def _texts(self) -> list[mavlink2.MAVLink_message]:
        texts = self.mission.texts
        out = [self._text(t) for t in texts]
        texts.clear()
        return out

    @staticmethod
    def _text(text: str, severity: int = 6) -> mavlink2.MAVLink_message:
        return mavlink2.MAVLink_statustext_message(severity, text.encode()[:50])

    # ------------------------------------------------------------------ input

    def handle(self, msg: Any) -> list[mavlink2.MAVLink_message]:
        """Answers to a message addressed to the autopilot (sysid, component 1 or 0)."""
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            return self.command(msg)
        if kind == "SET_MODE":
            name = self.flavour.mode_name(msg.custom_mode)
            if name is not None:
                self.set_mode(name)
            return []
        if kind == "COMMAND_ACK":
            self.runner.on_command_ack(msg)
            return []
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            self.position_target(msg)
            return []
        if kind in MISSION_MESSAGES:
            out = self.mission.handle(self.now, msg)
            if kind == "MISSION_SET_CURRENT" and not out:
                out = self._texts()
            return out
        return []

    def command(self, msg: Any) -> list[mavlink2.MAVLink_message]:
        """COMMAND_LONG / COMMAND_INT to the autopilot: the ACK (and what follows it); nothing
        for a broadcast command the autopilot does not handle."""
        result, follow = self._run_command(msg)
        if result is None:
            if msg.target_component == 0:
                return []
            result = MAV_RESULT_UNSUPPORTED
        ack = mavlink2.MAVLink_command_ack_message(
            msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        return [ack, *follow]

    def _run_command(self, msg: Any) -> tuple[int | None, list[Any]]:
        c = msg.command
        p = (msg.param1, msg.param2, msg.param3, msg.param4)
        q, fl = self.quad, self.flavour
        if c == MAV_CMD_SET_MESSAGE_INTERVAL:
            return set_interval(self, int(p[0]), p[1]), []
        if c == MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1.0:
                q.armed = True
                return MAV_RESULT_ACCEPTED, [self._text("Arming motors")]
            if q.landed or p[1] == FORCE_DISARM:
                q.armed = False
                return MAV_RESULT_ACCEPTED, []
            return MAV_RESULT_FAILED, [self._text("Disarm refused: flying", 4)]
        if c == MAV_CMD_DO_SET_MODE:
            px4 = fl.name == "px4"
            custom = (int(p[1]) << 16) | (int(p[2]) << 24) if px4 else int(p[1])
            name = fl.mode_name(custom)
            ok = name is not None and self.set_mode(name)
            return (MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED), []
        if c == MAV_CMD_NAV_TAKEOFF:
            if not q.armed or (fl.name == "ardupilot" and self.mode != "GUIDED"):
                return MAV_RESULT_FAILED, []
            altitude = msg.param7 if msg.get_type() == "COMMAND_LONG" else msg.z
            if fl.name == "px4":
                self.set_mode("TAKEOFF")
            q.setpoint_m, q.descent_m_s = (q.position_m[0], q.position_m[1], -altitude), None
            return MAV_RESULT_ACCEPTED, []
        if c == MAV_CMD_NAV_LAND:
            return MAV_RESULT_ACCEPTED if self.set_mode(fl.land_mode) else MAV_RESULT_FAILED, []
        if c == MAV_CMD_MISSION_START:
            first = int(p[0]) if p[0] > 0 else self.runner.first_item
            if len(self.mission.items) <= self.runner.first_item or not q.armed:
                return MAV_RESULT_FAILED, [self._text("Mission start refused", 4)]
            if q.landed and missing_takeoff(fl, self.mission.items):
                return MAV_RESULT_FAILED, [self._text("Auto: Missing Takeoff Cmd", 2)]
            self.mode = fl.mission_mode
            self.runner.start(self.now, first)
            return MAV_RESULT_ACCEPTED, []
        if c == MAV_CMD_DO_SET_MISSION_CURRENT:
            out = self.mission.set_current(int(p[0]))
            return (MAV_RESULT_ACCEPTED if out else MAV_RESULT_DENIED), out
        if c in (MAV_CMD_REQUEST_MESSAGE, MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            wanted = MSG_AUTOPILOT_VERSION if c != MAV_CMD_REQUEST_MESSAGE else int(p[0])
            reply = self._requested(wanted)
            return (MAV_RESULT_ACCEPTED, [reply]) if reply else (MAV_RESULT_DENIED, [])
        if c == MAV_CMD_GET_HOME_POSITION:
            return MAV_RESULT_ACCEPTED, [self._requested(MSG_HOME_POSITION)]
        return None, []

    def _requested(self, msg_id: int) -> Any:
        if msg_id == MSG_AUTOPILOT_VERSION:
            return mavlink2.MAVLink_autopilot_version_message(
                CAPABILITIES, 0x04050000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.sysid
            )
        if msg_id == MSG_HOME_POSITION:
            lat, lon = self.geo.to_global((0.0, 0.0, 0.0))
            alt = round(self.flavour.home_alt_m * 1000)
            return mavlink2.MAVLink_home_position_message(
                lat, lon, alt, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0
            )
        if msg_id == 0:
            return self.heartbeat()
        return None


def set_interval(sim: VehicleSim, msg_id: int, interval_us: float) -> int:
    """MAV_CMD_SET_MESSAGE_INTERVAL as the command defines param 2: an interval in microseconds,
    -1 to stop the stream, 0 for the default rate; the MAV_RESULT."""
    stream = STREAMS.get(msg_id)
    if stream is None:
        return MAV_RESULT_DENIED
    name, default_hz, most_hz = stream
    if interval_us == -1.0:
        rate = 0.0
    elif interval_us == 0.0:
        rate = default_hz
    elif interval_us > 0.0:
        rate = 1e6 / interval_us
    else:
        return MAV_RESULT_DENIED
    if not 0.0 <= rate <= most_hz:
        return MAV_RESULT_DENIED
    setattr(sim, name, rate)
    return MAV_RESULT_ACCEPTED


def answer_command(sim: VehicleSim, msg: mavlink2.MAVLink_message) -> mavlink2.MAVLink_message:
    """The autopilot's COMMAND_ACK for a command addressed to it."""
    ack: mavlink2.MAVLink_message = sim.command(msg)[0]
    return ack


def _known_to_common(msg: mavlink2.MAVLink_message) -> bool:
    """True for a message an ArduPilot with the common dialect can check (CRC_EXTRA known)."""
    return msg.get_msgId() in mavlink2.mavlink_map and msg.get_type() != "BAD_DATA"


def addressed(msg: Any, sysid: int) -> tuple[bool, bool]:
    """(for the autopilot, for it alone): whether ``msg`` targets (sysid or 0, component 1 or 0),
    and whether it targets component 1 of ``sysid`` only (then it is not routed on)."""
    target_system = getattr(msg, "target_system", None)
    if target_system is None:
        return False, False
    target_component = getattr(msg, "target_component", 0)
    mine = target_system in (0, sysid) and target_component in (0, 1)
    return mine, (target_system, target_component) == (sysid, 1)


def main(argv: list[str] | None = None) -> int:
    """Run the vehicle in real time until SIGINT/SIGTERM or ``--duration``."""
    parser = argparse.ArgumentParser(
        allow_abbrev=False, prog="python -m sitl_scripts.vehicle", description=__doc__
    )
    parser.add_argument("--link", action="append", required=True, help="pymavlink connection URL")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--sway-deg", type=float, default=5.0, help="roll sway amplitude (deg)")
    parser.add_argument(
        "--lean-deg", default="0,0", help="steady roll,pitch on top of the sway (deg)"
    )
    parser.add_argument("--attitude-hz", type=float, default=50.0)
    parser.add_argument("--duration", type=float, default=0.0, help="stop after (s); 0 = never")
    parser.add_argument("--autopilot", choices=sorted(FLAVOURS), default="ardupilot")
    parser.add_argument("--sysid", type=int, default=1)
    parser.add_argument("--start", choices=("air", "ground"), default="air")
    parser.add_argument(
        "--armed", action="store_true", help="started in the air: report the vehicle armed"
    )
    parser.add_argument("--wind", default="0,0,0", help="mean wind north,east,down (m/s)")
    parser.add_argument("--gust", type=float, default=0.0, help="gust standard deviation (m/s)")
    parser.add_argument(
        "--payload-timeout", type=float, default=5.0, help="PX4: wait for a payload ACK (s)"
    )
    args = parser.parse_args(argv)
    mean = tuple(float(v) for v in args.wind.split(","))
    if len(mean) != 3:
        parser.error("--wind takes three numbers")
    lean = tuple(math.radians(float(v)) for v in args.lean_deg.split(","))
    if len(lean) != 2:
        parser.error("--lean-deg takes two numbers")
    sim = VehicleSim(
        seed=args.seed,
        sway=Sway(
            roll_amp_rad=math.radians(args.sway_deg),
            pitch_amp_rad=math.radians(args.sway_deg / 2),
            yaw_rate_rad_s=0.0,
            yaw0_rad=HEADING_RAD,
        ),
        lean_rad=(lean[0], lean[1]),
        attitude_hz=args.attitude_hz,
        flavour=FLAVOURS[args.autopilot],
        airborne=args.start == "air",
        armed=args.armed,
        wind=Wind((mean[0], mean[1], mean[2]), args.gust, seed=args.seed),
        sysid=args.sysid,
        payload_timeout_s=args.payload_timeout,
    )
    os.environ["MAVLINK20"] = "1"  # mavutil picks the wire protocol from the environment
    links = [
        mavutil.mavlink_connection(
            url, source_system=args.sysid, source_component=1, dialect="common"
        )
        for url in args.link
    ]
    for link in links:
        link.mav.robust_parsing = True
    stopping = stop_on_signals()
    start = time.monotonic()
    dropped = forwarded = 0
    while not stopping():
        t = time.monotonic() - start
        if args.duration and t > args.duration:
            break
        for msg in sim.step(t):
            for link in links:
                link.mav.send(msg)
        for i, link in enumerate(links):
            while (msg := link.recv_msg()) is not None:
                if not _known_to_common(msg):
                    dropped += 1
                    continue
                mine, only_mine = addressed(msg, args.sysid)
                if mine and (msg.get_srcSystem(), msg.get_srcComponent()) != (args.sysid, 1):
                    for reply in sim.handle(msg):
                        link.mav.send(reply)
                if only_mine:
                    continue
                for j, other in enumerate(links):
                    if j != i:
                        other.write(msg.get_msgbuf())
                        forwarded += 1
        time.sleep(0.002)
    print(f"vehicle: forwarded {forwarded}, dropped {dropped} unknown messages", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
