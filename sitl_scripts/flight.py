"""A quadcopter as a point mass: position control, tilt that follows the acceleration, gusty wind.

Sans-I/O and seeded: ``Quadcopter.step(dt)`` advances the state by ``dt`` seconds. The position
controller turns a setpoint (NED, m) into a velocity demand (limited), then into an acceleration
demand (PI on velocity, limited); the attitude follows the tilt that acceleration needs through a
first-order lag, and the airframe accelerates with its actual tilt, against drag relative to the
air. The wind is a seeded mean plus Ornstein-Uhlenbeck gusts on each axis. A stand-in for
testing a companion computer, not a flight stack.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from payload_ctrl.vectors import Vec3

G_M_S2 = 9.80665


@dataclass
class Wind:
    """Mean wind plus gusts (m/s, NED): an Ornstein-Uhlenbeck process on each axis, seeded."""

    mean_m_s: Vec3 = (0.0, 0.0, 0.0)
    gust_sigma_m_s: float = 0.0
    """Standard deviation of the gusts around the mean (m/s)."""
    gust_tau_s: float = 2.0
    """Correlation time of the gusts (s)."""
    seed: int = 1
    _gust: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    _rng: random.Random = field(init=False)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)

    def step(self, dt: float) -> Vec3:
        """Advance the gusts by ``dt`` (s); the wind (m/s, NED) now."""
        if self.gust_sigma_m_s > 0.0:
            a = math.exp(-dt / self.gust_tau_s)
            b = self.gust_sigma_m_s * math.sqrt(1.0 - a * a)
            for i in range(3):
                scale = 0.3 if i == 2 else 1.0  # vertical gusts are weaker
                self._gust[i] = a * self._gust[i] + scale * b * self._rng.gauss(0.0, 1.0)
        m = self.mean_m_s
        return (m[0] + self._gust[0], m[1] + self._gust[1], m[2] + self._gust[2])


@dataclass
class FlightLimits:
    """The position controller's gains and limits."""

    speed_xy_m_s: float = 3.0
    speed_up_m_s: float = 1.5
    speed_down_m_s: float = 0.8
    accel_m_s2: float = 4.0
    tilt_max_rad: float = math.radians(30.0)
    pos_gain_1_s: float = 1.2
    vel_gain_1_s: float = 3.0
    vel_integral_1_s2: float = 1.0
    attitude_tau_s: float = 0.12
    drag_1_s: float = 0.35
    """Linear drag (1/s) on the velocity relative to the air."""


@dataclass
class Quadcopter:
    """State (NED, m, m/s, rad) and the controller; ``step`` advances both.

    On the ground (``landed``) it stays put until armed and given a setpoint above it.
    """

    position_m: Vec3 = (0.0, 0.0, 0.0)
    velocity_m_s: Vec3 = (0.0, 0.0, 0.0)
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    armed: bool = False
    landed: bool = True
    setpoint_m: Vec3 | None = None
    """Where the controller flies to; None: hold the current position."""
    descent_m_s: float | None = None
    """When set, descend at this speed at the setpoint's x/y until on the ground (landing)."""
    wind: Wind = field(default_factory=Wind)
    limits: FlightLimits = field(default_factory=FlightLimits)
    rates_rad_s: Vec3 = (0.0, 0.0, 0.0)
    """Euler angle rates (roll, pitch, yaw) of the last step."""
    _integral: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def hold_here(self) -> None:
        """Hold the current position from now on."""
        self.setpoint_m = self.position_m
        self.descent_m_s = None

    def step(self, dt: float) -> None:
        """Advance by ``dt`` seconds (keep it at or below 0.02 s)."""
        wind = self.wind.step(dt)
        lim = self.limits
        if not self.armed or (self.landed and not self._wants_up()):
            self.velocity_m_s = (0.0, 0.0, 0.0)
            self.rates_rad_s = (0.0, 0.0, 0.0)
            self.roll_rad = self.pitch_rad = 0.0
            self._integral = [0.0, 0.0, 0.0]
            return
        self.landed = False
        demand = self._acceleration_demand(dt)
        # tilt that the horizontal demand needs, in the heading frame, limited
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        a_fwd = c * demand[0] + s * demand[1]
        a_right = -s * demand[0] + c * demand[1]
        lift = G_M_S2 - demand[2]
        t_max = lim.tilt_max_rad
        pitch_want = max(-t_max, min(t_max, -math.atan2(a_fwd, lift)))
        roll_want = max(-t_max, min(t_max, math.atan2(a_right, lift)))
        k = 1.0 - math.exp(-dt / lim.attitude_tau_s)
        roll0, pitch0 = self.roll_rad, self.pitch_rad
        self.roll_rad += k * (roll_want - self.roll_rad)
        self.pitch_rad += k * (pitch_want - self.pitch_rad)
        self.rates_rad_s = ((self.roll_rad - roll0) / dt, (self.pitch_rad - pitch0) / dt, 0.0)
        # what the actual tilt gives, plus drag relative to the air
        lift_now = max(0.0, lift)
        fwd = -math.tan(self.pitch_rad) * lift_now
        right = math.tan(self.roll_rad) * lift_now
        v = self.velocity_m_s
        accel = (
            c * fwd - s * right - lim.drag_1_s * (v[0] - wind[0]),
            s * fwd + c * right - lim.drag_1_s * (v[1] - wind[1]),
            demand[2] - lim.drag_1_s * (v[2] - wind[2]),
        )
        v = (v[0] + accel[0] * dt, v[1] + accel[1] * dt, v[2] + accel[2] * dt)
        p = self.position_m
        p = (p[0] + v[0] * dt, p[1] + v[1] * dt, p[2] + v[2] * dt)
        if p[2] >= 0.0 and v[2] >= 0.0:  # touched the ground going down
            p, v = (p[0], p[1], 0.0), (0.0, 0.0, 0.0)
            self.landed = True
            self.roll_rad = self.pitch_rad = 0.0
            self.descent_m_s = None
            self.setpoint_m = p
        self.position_m, self.velocity_m_s = p, v

    def _wants_up(self) -> bool:
        sp = self.setpoint_m
        return sp is not None and sp[2] < self.position_m[2] - 0.05 and self.descent_m_s is None

    def _acceleration_demand(self, dt: float) -> Vec3:
        lim = self.limits
        sp = self.setpoint_m if self.setpoint_m is not None else self.position_m
        p, v = self.position_m, self.velocity_m_s
        want = [lim.pos_gain_1_s * (sp[i] - p[i]) for i in range(3)]
        if self.descent_m_s is not None:  # land: over the spot first, then down
            over = math.hypot(sp[0] - p[0], sp[1] - p[1]) < 0.5
            want[2] = self.descent_m_s if over else 0.0
        horizontal = math.hypot(want[0], want[1])
        if horizontal > lim.speed_xy_m_s:
            want[0] *= lim.speed_xy_m_s / horizontal
            want[1] *= lim.speed_xy_m_s / horizontal
        want[2] = max(-lim.speed_up_m_s, min(lim.speed_down_m_s, want[2]))
        out = []
        for i in range(3):
            error = want[i] - v[i]
            self._integral[i] = max(-3.0, min(3.0, self._integral[i] + error * dt))
            a = lim.vel_gain_1_s * error + lim.vel_integral_1_s2 * self._integral[i]
            out.append(max(-lim.accel_m_s2, min(lim.accel_m_s2, a)))
        return (out[0], out[1], out[2])

    def distance_to(self, point_m: Vec3) -> float:
        """Distance (m) from the vehicle to ``point_m``."""
        return math.dist(self.position_m, point_m)
