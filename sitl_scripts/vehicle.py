"""A simulated vehicle: a MAVLink stand-in for the autopilot, hovering with a seeded sway.

It sends what an autopilot sends a companion computer: HEARTBEAT (1 Hz, quadrotor, ArduPilot),
ATTITUDE and ATTITUDE_QUATERNION (default 50 Hz, with vibration noise on top of the sway) and
LOCAL_POSITION_NED (10 Hz, a slow seeded drift). Like ArduPilot it also routes: every message it
hears on one link that it can check (a message of the common dialect) goes out on the others;
messages it cannot check (a private dialect's) are dropped and counted.

Run: ``python -m sitl_scripts.vehicle --link udpout:127.0.0.1:14560 --link udpin:0.0.0.0:14550``.
"""

from __future__ import annotations

import argparse
import math
import os
import random
import signal
import sys
import time
from dataclasses import dataclass, field

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from payload_ctrl.estimation.angles import euler_rates_to_body_rates, euler_to_quaternion
from payload_ctrl.estimation.synthetic import Sway

MAV_TYPE_QUADROTOR = 2
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_STATE_ACTIVE = 4
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128


@dataclass
class VehicleSim:
    """The vehicle's motion and the messages it sends, stepped with time (sans-I/O).

    ``t`` is the vehicle's own clock (s since boot), which goes into ``time_boot_ms``.
    """

    seed: int = 1
    sway: Sway = field(default_factory=lambda: Sway(yaw_rate_rad_s=0.0, yaw0_rad=0.3))
    attitude_hz: float = 50.0
    """ATTITUDE and ATTITUDE_QUATERNION rate (Hz); 0 = not sent."""
    position_hz: float = 10.0
    """LOCAL_POSITION_NED rate (Hz); 0 = not sent."""
    vibration_rad: float = 0.01
    noise_rad: float = 0.002
    home_ned_m: tuple[float, float, float] = (0.0, 0.0, -1.5)
    armed: bool = False
    """HEARTBEAT base_mode says armed (MAV_MODE_FLAG_SAFETY_ARMED)."""
    _rng: random.Random = field(init=False)
    _next: dict[str, float] = field(init=False)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)
        self._next = {"heartbeat": 0.0, "attitude": 0.0, "position": 0.0}

    def attitude_at(
        self, t: float
    ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The true (roll, pitch, yaw) (rad) and Euler rates (rad/s) at ``t``."""
        return self.sway.at(t)

    def position_at(self, t: float) -> tuple[float, float, float]:
        """The true hover position (m, NED): a slow circle of 5 cm around home."""
        x, y, z = self.home_ned_m
        return (x + 0.05 * math.cos(0.2 * t), y + 0.05 * math.sin(0.2 * t), z)

    def step(self, t: float) -> list[mavlink2.MAVLink_message]:
        """Messages due at vehicle time ``t`` (s)."""
        out: list[mavlink2.MAVLink_message] = []
        boot_ms = int(t * 1000)
        if t >= self._next["heartbeat"]:
            self._next["heartbeat"] = t + 1.0
            out.append(
                mavlink2.MAVLink_heartbeat_message(
                    MAV_TYPE_QUADROTOR,
                    MAV_AUTOPILOT_ARDUPILOTMEGA,
                    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                    | (MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0),
                    0,
                    MAV_STATE_ACTIVE,
                    3,
                )
            )
        if self.attitude_hz > 0.0 and t >= self._next["attitude"]:
            self._next["attitude"] = t + 1.0 / self.attitude_hz
            (roll, pitch, yaw), (droll, dpitch, dyaw) = self.attitude_at(t)
            vib = self.vibration_rad * math.sin(2 * math.pi * 37.0 * t)
            roll_m = roll + vib + self._rng.gauss(0.0, self.noise_rad)
            pitch_m = pitch - vib + self._rng.gauss(0.0, self.noise_rad)
            p, q, r = euler_rates_to_body_rates(roll, pitch, droll, dpitch, dyaw)
            out.append(mavlink2.MAVLink_attitude_message(boot_ms, roll_m, pitch_m, yaw, p, q, r))
            w, x, y, z = euler_to_quaternion(roll_m, pitch_m, yaw)
            out.append(
                mavlink2.MAVLink_attitude_quaternion_message(
                    boot_ms, w, x, y, z, p, q, r, [0.0, 0.0, 0.0, 0.0]
                )
            )
        if self.position_hz > 0.0 and t >= self._next["position"]:
            self._next["position"] = t + 1.0 / self.position_hz
            x, y, z = self.position_at(t)
            vx = -0.05 * 0.2 * math.sin(0.2 * t)
            vy = 0.05 * 0.2 * math.cos(0.2 * t)
            out.append(mavlink2.MAVLink_local_position_ned_message(boot_ms, x, y, z, vx, vy, 0.0))
        return out


MAV_CMD_SET_MESSAGE_INTERVAL = 511
DEFAULT_ATTITUDE_HZ = 50.0
DEFAULT_POSITION_HZ = 10.0
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3


def answer_command(sim: VehicleSim, msg: mavlink2.MAVLink_message) -> mavlink2.MAVLink_message:
    """The autopilot's COMMAND_ACK for a command addressed to it (SET_MESSAGE_INTERVAL only).

    As MAV_CMD_SET_MESSAGE_INTERVAL defines param 2: an interval in microseconds, -1 to stop the
    stream, 0 for the default rate. ATTITUDE (30) and ATTITUDE_QUATERNION (31) share one rate.
    """
    result = MAV_RESULT_UNSUPPORTED
    if msg.command == MAV_CMD_SET_MESSAGE_INTERVAL:
        msg_id, interval_us = int(msg.param1), msg.param2
        defaults = {30: DEFAULT_ATTITUDE_HZ, 31: DEFAULT_ATTITUDE_HZ, 32: DEFAULT_POSITION_HZ}
        if interval_us == -1.0:
            rate = 0.0
        elif interval_us == 0.0:
            rate = defaults.get(msg_id, 0.0)
        else:
            rate = 1e6 / interval_us if interval_us > 0 else math.nan
        if msg_id in (30, 31) and 0.0 <= rate <= 200.0:
            sim.attitude_hz, result = rate, MAV_RESULT_ACCEPTED
        elif msg_id == 32 and 0.0 <= rate <= 50.0:
            sim.position_hz, result = rate, MAV_RESULT_ACCEPTED
        else:
            result = MAV_RESULT_DENIED
    return mavlink2.MAVLink_command_ack_message(
        msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
    )


def _known_to_common(msg: mavlink2.MAVLink_message) -> bool:
    """True for a message an ArduPilot with the common dialect can check (CRC_EXTRA known)."""
    return msg.get_msgId() in mavlink2.mavlink_map and msg.get_type() != "BAD_DATA"


def main(argv: list[str] | None = None) -> int:
    """Run the vehicle in real time until SIGINT/SIGTERM or ``--duration``."""
    parser = argparse.ArgumentParser(prog="python -m sitl_scripts.vehicle", description=__doc__)
    parser.add_argument("--link", action="append", required=True, help="pymavlink connection URL")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--sway-deg", type=float, default=5.0, help="roll sway amplitude (deg)")
    parser.add_argument("--attitude-hz", type=float, default=50.0)
    parser.add_argument("--duration", type=float, default=0.0, help="stop after (s); 0 = never")
    parser.add_argument("--armed", action="store_true", help="report the vehicle armed")
    args = parser.parse_args(argv)
    sim = VehicleSim(
        seed=args.seed,
        sway=Sway(
            roll_amp_rad=math.radians(args.sway_deg),
            pitch_amp_rad=math.radians(args.sway_deg / 2),
            yaw_rate_rad_s=0.0,
            yaw0_rad=0.3,
        ),
        attitude_hz=args.attitude_hz,
        armed=args.armed,
    )
    os.environ["MAVLINK20"] = "1"  # mavutil picks the wire protocol from the environment
    links = [
        mavutil.mavlink_connection(url, source_system=1, source_component=1, dialect="common")
        for url in args.link
    ]
    for link in links:
        link.mav.robust_parsing = True
    stop = False

    def on_signal(signum: int, frame: object) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    start = time.monotonic()
    dropped = forwarded = 0
    while not stop:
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
                if msg.get_type() == "COMMAND_LONG" and (
                    msg.target_system,
                    msg.target_component,
                ) == (
                    1,
                    1,
                ):
                    link.mav.send(answer_command(sim, msg))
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
