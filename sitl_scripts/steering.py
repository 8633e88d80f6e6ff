"""The companion steering the hover over the object: SET_POSITION_TARGET_LOCAL_NED in GUIDED
(ArduPilot) / OFFBOARD (PX4), from the vision fixes. Sans-I/O.

The vision node's fixes are the object in LOCAL_NED, made with the autopilot's own position
estimate, so a GNSS's wander is in them as it is in the estimate the autopilot flies on: a
target of (fix - where the arm wants the object) puts the object at the arm's grab point
whatever the wander (the same cancellation ArduPilot's precision loiter gets from LANDING_TARGET:
AC_PrecLand's target in the EKF frame is the vehicle's estimate plus the relative fix). An
alpha-beta track on the fixes gives the target's velocity (sent as the setpoint's velocity, the
feed-forward both autopilots take) and carries the fix over its latency to now.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from payload_ctrl.vectors import Vec3

MAV_FRAME_LOCAL_NED = 1
POSITION_IGNORED = 0b111
VELOCITY_IGNORED = 0b111000
"""POSITION_TARGET_TYPEMASK bits: x, y, z ignored; vx, vy, vz ignored."""


def position_target(msg: Any) -> tuple[Vec3, Vec3] | None:
    """(position m, velocity m/s) a SET_POSITION_TARGET_LOCAL_NED asks for (velocity zero
    where its bits say ignored); None for another frame, ignored or not finite positions."""
    position = (msg.x, msg.y, msg.z)
    if (
        msg.coordinate_frame != MAV_FRAME_LOCAL_NED
        or msg.type_mask & POSITION_IGNORED
        or not all(math.isfinite(v) for v in position)
    ):
        return None
    velocity = (msg.vx, msg.vy, msg.vz)
    if msg.type_mask & VELOCITY_IGNORED or not all(math.isfinite(v) for v in velocity):
        velocity = (0.0, 0.0, 0.0)
    return position, velocity


@dataclass
class Steering:
    """``on_fix`` with each vision fix; ``setpoint(now)``: the position target and velocity."""

    offset_m: Vec3
    """The object from the vehicle where the arm grabs best (m, NED)."""
    alpha: float = 0.35
    beta: float = 0.05
    _p: list[float] | None = None
    _v: list[float] | None = None
    _t: float = 0.0

    def on_fix(self, stamp_s: float, fix_m: Vec3) -> None:
        """A vision fix of the object (LOCAL_NED, m) observed at ``stamp_s`` (s)."""
        if self._p is None or self._v is None:
            self._p, self._v, self._t = list(fix_m), [0.0, 0.0, 0.0], stamp_s
            return
        dt = stamp_s - self._t
        if dt <= 0.0:
            return
        for i in range(3):
            predicted = self._p[i] + self._v[i] * dt
            residual = fix_m[i] - predicted
            self._p[i] = predicted + self.alpha * residual
            self._v[i] += self.beta * residual / dt
        self._t = stamp_s

    def setpoint(self, now_s: float) -> tuple[Vec3, Vec3] | None:
        """(position m, velocity m/s) for SET_POSITION_TARGET_LOCAL_NED at ``now_s``; None
        before the first fix."""
        if self._p is None or self._v is None:
            return None
        ahead = now_s - self._t
        p, v, o = self._p, self._v, self.offset_m
        return (
            (p[0] + v[0] * ahead - o[0], p[1] + v[1] * ahead - o[1], p[2] + v[2] * ahead - o[2]),
            (v[0], v[1], v[2]),
        )
