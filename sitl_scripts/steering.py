"""The companion steering the hover over the object: SET_POSITION_TARGET_LOCAL_NED in GUIDED
(ArduPilot) / OFFBOARD (PX4), from the vision fixes and the vehicle's LOCAL_POSITION_NED.
Sans-I/O.

The vision node's fixes are the object in LOCAL_NED made with the autopilot's own position
estimate (the estimate plus what the camera sees), so the fix less the estimate at the fix's
stamp is the object relative to the vehicle, whatever a GNSS's wander. The steering tracks that
relative position (alpha-beta) and the object's own velocity: the relative one plus the
vehicle's (the EKF's velocity, which has no wander; the rate of the fixes in LOCAL_NED has the
wander's rate in it, a few cm/s with a GNSS, and flown as a feed-forward it moves the vehicle
by that). Each setpoint, carried over the latency to now:

- position: the estimate now plus the relative error (the object less where the arm wants it):
  the autopilot's own position loop then closes on the relative error, as ArduPilot's precision
  loiter flies AC_PrecLand's target (the vehicle's estimate plus the relative fix,
  ``ModeLoiter::precision_loiter_xy``);
- velocity: the object's, as feed-forward (both autopilots take it: ArduPilot
  ``ModeGuided::set_destination_posvelaccel``, PX4 ``trajectory_setpoint.velocity``);
- acceleration: an outer PID on the relative error, ``OuterLoop``, sent as the
  acceleration feed-forward both take (ArduPilot AC_PosControl ``input_pos_vel_accel_xy`` adds
  it to the desired acceleration; PX4 PositionControl adds ``trajectory_setpoint.acceleration``
  to its velocity PID's output). At the autopilots' default position gains (PSC_POSXY_P 1,
  PSC_VELXY_P 2; MPC_XY_P 0.95) the hold is too soft for turbulence (docs/capture-bench.md); the
  outer loop stiffens it from the relative fix, which at 4 mm / 30 ms is far better than the
  estimate the autopilot holds on.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from payload_ctrl.vectors import Vec3

MAV_FRAME_LOCAL_NED = 1
POSITION_IGNORED = 0b111
VELOCITY_IGNORED = 0b111000
ACCELERATION_IGNORED = 0b111000000
"""POSITION_TARGET_TYPEMASK bits: x, y, z ignored; vx, vy, vz ignored; afx, afy, afz ignored."""
ZERO: Vec3 = (0.0, 0.0, 0.0)


def position_target(msg: Any) -> tuple[Vec3, Vec3, Vec3] | None:
    """(position m, velocity m/s, acceleration m/s^2) a SET_POSITION_TARGET_LOCAL_NED asks for
    (velocity, acceleration zero where its bits say ignored or not finite); None for another
    frame, ignored or not finite positions."""
    position = (msg.x, msg.y, msg.z)
    if (
        msg.coordinate_frame != MAV_FRAME_LOCAL_NED
        or msg.type_mask & POSITION_IGNORED
        or not all(math.isfinite(v) for v in position)
    ):
        return None
    velocity = _taken((msg.vx, msg.vy, msg.vz), msg.type_mask & VELOCITY_IGNORED)
    accel = _taken((msg.afx, msg.afy, msg.afz), msg.type_mask & ACCELERATION_IGNORED)
    return position, velocity, accel


def _taken(values: Vec3, ignored: int) -> Vec3:
    return ZERO if ignored or not all(math.isfinite(v) for v in values) else values


@dataclass(frozen=True)
class OuterLoop:
    """The acceleration the steering adds on the relative error e (m) and its rate (m/s):
    ``p * e + d * de/dt + i * integral(e)`` (1/s^2, 1/s, 1/s^3), at most ``accel_max_m_s2``,
    the integral's share at most ``integral_max_m_s2``. ``OuterLoop(0, 0, 0)``: none."""

    p: float = 12.0
    d: float = 5.0
    i: float = 6.0
    accel_max_m_s2: float = 4.0
    integral_max_m_s2: float = 2.0
    error_max_m: float = 0.1
    rate_max_m_s: float = 0.3
    """The error and its rate, per axis, the P and D terms take at most (m, m/s): beyond them
    the autopilot's own loop does the rest. Unbounded, a large error asks for accelerations
    faster than ArduPilot's jerk limit lets through, and the loop limit-cycles."""
    stale_s: float = 0.5
    """A relative fix older than this (s) drives no acceleration (the integral is kept), nor is
    it carried on: the steering holds the last target made from a fresh one, still. Carried on,
    a track of a few fixes at the camera's edge flew the vehicle into the ground."""
    within_m: float = 0.5
    """The loop takes over once the horizontal error is first within this (m), the approach
    being the autopilot's, and holds on from then (a gust that pushes the vehicle farther is
    when it is wanted); its integral grows only within it. At 0.3 m, 3 of 100 still-object
    missions never took it over: the autopilot's own loop left the vehicle 0.3-0.44 m off the
    object for the whole 12 s to arrive."""
    filter_hz: float = 1.5
    """The acceleration's first-order low-pass (Hz): the fixes' noise off the airframe; 0: none.
    At 1.5 Hz it halves what the loop adds to the calm hover's attitude rate (0.098 to 0.068 rad/s
    rms; 0.051 without the loop) and leaves the hover error as it was."""


TROUGHS_S = 12.0
"""How far back (s) the lowest target before the magnet came on is taken from: about two of a
sea state 3 deck's longest peak periods (``sitl_scripts.deck``), not the whole flight (a
transient low target, or a grab lower down, would lift the bound for good)."""
REACQUIRED_S = 1.0
"""A fix this long (s) after the last starts the relative track again from it, the object's
velocity kept: predicted over the gap with the vehicle's velocity at its end, the relative
position was off by the vehicle's whole flight since (a search's metres), and the velocity
learnt from that residual was tens of metres a second."""
DESCENT_WHILE_ON_M = 0.10
"""How far (m) below the lowest target it made before the magnet came on the steering may
still take the vehicle while the magnet holds: a deck's heave to follow down to its troughs,
not a descent after the magnet."""


@dataclass
class Steering:
    """``on_position`` with each LOCAL_POSITION_NED, ``on_fix`` with each vision fix;
    ``setpoint(now)``: the position target, its velocity and acceleration."""

    offset_m: Vec3
    """The object from the vehicle where the arm grabs best (m, NED)."""
    loop: OuterLoop = field(default_factory=OuterLoop)
    alpha: float = 0.35
    beta: float = 0.05
    vertical_alpha: float = 0.6
    vertical_beta: float = 0.2
    """The vertical track's gains: a deck's heave (0.5-1 m/s^2 in sea state 2-3) leaves the
    horizontal's 0.35 / 0.05 some 8 cm behind (a hover-only run over the deck, p50), these 4."""
    _positions: deque[tuple[float, Vec3, Vec3]] = field(default_factory=lambda: deque(maxlen=64))
    """(stamp s, estimate m, velocity m/s) as LOCAL_POSITION_NED gave them."""
    _rel: list[float] | None = None
    """The object from the vehicle at ``_t`` (m, NED)."""
    _v: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    """The object's velocity (m/s, NED)."""
    _t: float = 0.0
    _integral: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    _last_s: float | None = None
    _accel: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    _engaged: bool = False
    _held: Vec3 | None = None
    """The last position target made from a fresh fix (m, estimate frame)."""
    _lowest_m: float | None = None
    """While set (``bound_descent``): the lowest height (m, estimate frame, down) a target may
    take."""
    _targets_down: deque[tuple[float, float]] = field(default_factory=deque)
    """(time s, height m, estimate frame, down) of the targets made from fresh fixes while
    unbound, over the last ``TROUGHS_S``."""

    def bound_descent(self, bound: bool) -> None:
        """Let the targets go no more than ``DESCENT_WHILE_ON_M`` below the lowest one made
        before (``bound``), or follow the object's height freely again. While the magnet is on,
        the object may hang on it: a vehicle following its height would descend after its own
        magnet; bound to the troughs it followed before, it still follows a deck's heave."""
        if not bound:
            self._lowest_m = None
        elif self._lowest_m is None and self._targets_down:
            deepest = max(z for _, z in self._targets_down)
            self._lowest_m = deepest + DESCENT_WHILE_ON_M

    def on_position(self, stamp_s: float, estimate_m: Vec3, velocity_m_s: Vec3) -> None:
        """The vehicle's LOCAL_POSITION_NED: its estimate (m) and velocity (m/s) at ``stamp_s``."""
        if not self._positions or stamp_s > self._positions[-1][0]:
            self._positions.append((stamp_s, estimate_m, velocity_m_s))

    def _vehicle_at(self, stamp_s: float) -> tuple[Vec3, Vec3] | None:
        """The estimate and velocity at ``stamp_s``: the last report before it, carried on."""
        before = [p for p in self._positions if p[0] <= stamp_s]
        if not before:
            return None
        t, est, vel = before[-1]
        age = stamp_s - t
        return (est[0] + vel[0] * age, est[1] + vel[1] * age, est[2] + vel[2] * age), vel

    def on_fix(self, stamp_s: float, fix_m: Vec3) -> None:
        """A vision fix of the object (LOCAL_NED, m) observed at ``stamp_s`` (s); ignored before
        the first LOCAL_POSITION_NED at or before it."""
        vehicle = self._vehicle_at(stamp_s)
        if vehicle is None:
            return
        est = vehicle[0]
        self.on_relative_fix(stamp_s, (fix_m[0] - est[0], fix_m[1] - est[1], fix_m[2] - est[2]))

    def on_relative_fix(self, stamp_s: float, relative_m: Vec3) -> None:
        """The object from the vehicle (m, NED) observed at ``stamp_s`` (s); ignored before the
        first LOCAL_POSITION_NED at or before it (its velocity is needed)."""
        vehicle = self._vehicle_at(stamp_s)
        if vehicle is None:
            return
        vel = vehicle[1]
        rel = list(relative_m)
        dt = self.fix_age_s(stamp_s)
        if dt <= 0.0:
            return
        track = self._rel
        if track is None or dt > REACQUIRED_S:  # first seen, or seen again: the relative
            self._rel, self._t = rel, stamp_s  # position from this fix, the object's velocity
            return  # kept (from still at first: not the vehicle's, a search's metres a second)
        gains = ((self.alpha, self.beta),) * 2 + ((self.vertical_alpha, self.vertical_beta),)
        for i, (alpha, beta) in enumerate(gains):  # moving at the object's less the vehicle's
            predicted = track[i] + (self._v[i] - vel[i]) * dt
            residual = rel[i] - predicted
            track[i] = predicted + alpha * residual
            self._v[i] += beta * residual / dt
        self._t = stamp_s

    def fix_age_s(self, now_s: float) -> float:
        """How old (s) the latest fix is at ``now_s``; inf before the first."""
        return math.inf if self._rel is None else now_s - self._t

    @property
    def last_target_m(self) -> Vec3 | None:
        """The last position target made from a fresh fix (m, estimate frame), if any."""
        return self._held

    def setpoint(self, now_s: float) -> tuple[Vec3, Vec3, Vec3] | None:
        """(position m, velocity m/s, acceleration m/s^2) for SET_POSITION_TARGET_LOCAL_NED at
        ``now_s``; None before the first fresh fix; the last fresh target, still, once the fixes
        are older than ``OuterLoop.stale_s``."""
        vehicle = self._vehicle_at(now_s)
        if self._rel is None or vehicle is None:
            return None
        est, vel = vehicle
        age = self.fix_age_s(now_s)
        if age > self.loop.stale_s:  # no fresh fix: hold the last target, still
            self._last_s = now_s
            return None if self._held is None else (self._held, ZERO, ZERO)
        error = [self._rel[i] + (self._v[i] - vel[i]) * age - self.offset_m[i] for i in range(3)]
        velocity = (self._v[0], self._v[1], self._v[2])
        if self._lowest_m is not None and est[2] + error[2] > self._lowest_m:
            error[2] = self._lowest_m - est[2]
            velocity = (velocity[0], velocity[1], min(0.0, velocity[2]))
        position = (est[0] + error[0], est[1] + error[1], est[2] + error[2])
        self._held = position
        if self._lowest_m is None:
            recent = self._targets_down
            recent.append((now_s, position[2]))
            while recent[0][0] < now_s - TROUGHS_S:
                recent.popleft()
        accel = self._outer_loop(now_s, age, error, velocity, vel)
        self._last_s = now_s
        return position, velocity, accel

    def _outer_loop(
        self, now_s: float, age_s: float, error: list[float], target_v: Vec3, vel: Vec3
    ) -> Vec3:
        """The acceleration on the relative ``error`` (m) and its rate: the target's velocity
        ``target_v`` (bound as the target is: no faster down than it may go) less the
        vehicle's ``vel`` (m/s)."""
        loop = self.loop
        dt = 0.0 if self._last_s is None else max(0.0, now_s - self._last_s)
        within = math.hypot(error[0], error[1]) <= loop.within_m
        self._engaged = self._engaged or within
        if age_s > loop.stale_s or not self._engaged:
            self._accel = [0.0, 0.0, 0.0]
            return ZERO
        accel = []
        for i in range(3):
            limit = loop.integral_max_m_s2 / loop.i if loop.i > 0.0 else 0.0
            grown = self._integral[i] + (error[i] * dt if within else 0.0)
            self._integral[i] = max(-limit, min(limit, grown))
            e = max(-loop.error_max_m, min(loop.error_max_m, error[i]))
            rate = max(-loop.rate_max_m_s, min(loop.rate_max_m_s, target_v[i] - vel[i]))
            accel.append(loop.p * e + loop.d * rate + loop.i * self._integral[i])
        size = math.hypot(accel[0], accel[1])
        if size > loop.accel_max_m_s2:
            accel[:2] = [a * loop.accel_max_m_s2 / size for a in accel[:2]]
        accel[2] = max(-loop.accel_max_m_s2, min(loop.accel_max_m_s2, accel[2]))
        k = 1.0 - math.exp(-2.0 * math.pi * loop.filter_hz * dt) if loop.filter_hz > 0.0 else 1.0
        self._accel = [self._accel[i] + k * (accel[i] - self._accel[i]) for i in range(3)]
        return (self._accel[0], self._accel[1], self._accel[2])
