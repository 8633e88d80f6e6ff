"""A simulated vision source: the object's true position with seeded noise, dropouts and latency,
streamed to the arm as PAYLOAD_ARM_TARGET (LOCAL_NED) the way a companion vision node does.

The object lies at ``object_ned_m`` and drifts at ``velocity_m_s``; the camera sees it only when
the vehicle is within ``view_m`` of it (horizontally, and not higher than ``view_m`` above it).
Each seen frame is dropped with probability ``dropout``, otherwise its position gets Gaussian
noise (``noise_m`` per axis) and goes out ``latency_s`` later stamped with the vehicle time of
the observation (``time_boot_ms`` of the vehicle's clock, learned from LOCAL_POSITION_NED).

Run: ``python -m sitl_scripts.vision --vehicle udpout:127.0.0.1:14552 --arm 127.0.0.1:14560
--object 6,2,0``.
"""

from __future__ import annotations

import argparse
import math
import os
import random
import socket
import sys
import time
from dataclasses import dataclass, field

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.tools.stopping import stop_on_signals
from payload_ctrl.vectors import Vec3

FRAME_LOCAL_NED = 1


@dataclass
class VisionSource:
    """Sans-I/O: ``observe`` at the camera's rate, ``due`` the frames whose latency has passed."""

    object_ned_m: Vec3
    velocity_m_s: Vec3 = (0.0, 0.0, 0.0)
    noise_m: float = 0.01
    dropout: float = 0.05
    latency_s: float = 0.05
    view_m: float = 1.5
    seed: int = 1
    _rng: random.Random = field(init=False)
    _queue: list[tuple[float, float, Vec3]] = field(default_factory=list)
    counters: dict[str, int] = field(default_factory=lambda: {"seen": 0, "dropped": 0})

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)

    def truth(self, t_s: float) -> Vec3:
        """The object's true position (m, NED) at vehicle time ``t_s``."""
        o, v = self.object_ned_m, self.velocity_m_s
        return (o[0] + v[0] * t_s, o[1] + v[1] * t_s, o[2] + v[2] * t_s)

    def observe(self, t_s: float, vehicle_ned_m: Vec3) -> None:
        """A camera frame at vehicle time ``t_s`` with the vehicle at ``vehicle_ned_m``."""
        p = self.truth(t_s)
        horizontal = math.hypot(p[0] - vehicle_ned_m[0], p[1] - vehicle_ned_m[1])
        above = p[2] - vehicle_ned_m[2]
        if horizontal <= self.view_m and 0.0 < above <= self.view_m:
            self.observe_point(t_s, p)

    def observe_point(self, t_s: float, point_m: Vec3) -> None:
        """A frame that sees ``point_m`` (any frame) at ``t_s``: dropped, or noised and queued."""
        if self._rng.random() < self.dropout:
            self.counters["dropped"] += 1
            return
        self.counters["seen"] += 1
        n, sigma = self._rng.gauss, self.noise_m
        seen = (point_m[0] + n(0.0, sigma), point_m[1] + n(0.0, sigma), point_m[2] + n(0.0, sigma))
        self._queue.append((t_s + self.latency_s, t_s, seen))

    def due(self, t_s: float) -> list[tuple[float, Vec3]]:
        """(observation time s, position m) of the frames to send at vehicle time ``t_s``."""
        ready = [(stamp, p) for at, stamp, p in self._queue if at <= t_s]
        self._queue = [q for q in self._queue if q[0] > t_s]
        return ready


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        allow_abbrev=False, prog="python -m sitl_scripts.vision", description=__doc__
    )
    parser.add_argument("--vehicle", required=True, help="pymavlink URL to hear the vehicle on")
    parser.add_argument("--arm", required=True, help="HOST:PORT of the controller's UDP link")
    parser.add_argument("--object", required=True, help="object north,east,down (m)")
    parser.add_argument("--drift", default="0,0,0", help="object velocity north,east,down (m/s)")
    parser.add_argument("--sysid", type=int, default=1)
    parser.add_argument("--hz", type=float, default=20.0)
    # the defaults sit in the middle of the capture bench's draw (noise 2-6 mm, dropouts
    # 0-20 %, latency 20-80 ms): a detector 0.2-0.3 m above the object
    parser.add_argument("--noise", type=float, default=0.004, help="std per axis (m)")
    parser.add_argument("--dropout", type=float, default=0.05, help="share of frames lost")
    parser.add_argument("--latency", type=float, default=0.05, help="camera to message (s)")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    obj = tuple(float(v) for v in args.object.split(","))
    drift = tuple(float(v) for v in args.drift.split(","))
    if len(obj) != 3 or len(drift) != 3:
        parser.error("--object and --drift take three numbers")
    source = VisionSource(
        (obj[0], obj[1], obj[2]), (drift[0], drift[1], drift[2]),
        args.noise, args.dropout, args.latency, seed=args.seed,
    )  # fmt: skip
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    vehicle = mavutil.mavlink_connection(
        args.vehicle, source_system=args.sysid, source_component=191
    )
    host, port = args.arm.rsplit(":", 1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = dialect.MAVLink(None, srcSystem=args.sysid, srcComponent=191)
    stopping = stop_on_signals()
    boot_offset: float | None = None  # vehicle time = monotonic - offset
    here: Vec3 | None = None
    next_frame = next_beat = 0.0
    while not stopping():
        now = time.monotonic()
        if now >= next_beat:
            next_beat = now + 1.0
            vehicle.mav.heartbeat_send(18, 8, 0, 0, 4)  # MAV_TYPE_ONBOARD_CONTROLLER
            sock.sendto(mav.heartbeat_encode(18, 8, 0, 0, 4).pack(mav), (host, int(port)))
        while (msg := vehicle.recv_msg()) is not None:
            if msg.get_type() == "LOCAL_POSITION_NED" and msg.get_srcSystem() == args.sysid:
                boot_offset = now - msg.time_boot_ms / 1000.0
                here = (msg.x, msg.y, msg.z)
        if boot_offset is not None and here is not None:
            t = now - boot_offset
            if now >= next_frame:
                next_frame = now + 1.0 / args.hz
                source.observe(t, here)
            for stamp, p in source.due(t):
                packet = mav.payload_arm_target_encode(
                    int(stamp * 1000), args.sysid, 0, FRAME_LOCAL_NED, *p,
                    math.nan, math.nan, math.nan,
                ).pack(mav)  # fmt: skip
                sock.sendto(packet, (host, int(port)))
        time.sleep(0.005)
    print(f"vision: {source.counters}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
