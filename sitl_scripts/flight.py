"""A quadcopter flown as its autopilot flies it: position hold, shaped attitude, motor lag, wind.

Sans-I/O and seeded: ``Quadcopter.step(dt)`` advances the state by ``dt`` seconds.

- The setpoint (NED, m, in the autopilot's estimate frame) is approached along a shaped path
  (speed and acceleration limited, as ArduPilot's WPNAV_SPEED / WPNAV_ACCEL and PX4's
  MPC_XY_CRUISE / MPC_ACC_HOR limit a position target), which the position controller follows
  with the autopilot's default gains (``HoldGains``): ArduPilot AC_PosControl (PSC_POSXY_P
  through ``sqrt_controller``, PSC_VELXY_P/I/D, PSC_POSZ_P, PSC_VELZ_P) or PX4 mc_pos_control
  (MPC_XY_P, MPC_XY_VEL_P/I/D_ACC, MPC_Z_P, MPC_Z_VEL_P/I_ACC).
- The acceleration it asks for, limited to the lean angle (ANGLE_MAX 30 deg / MPC_TILTMAX_AIR
  45 deg), is a lean demand that ``sitl_scripts.attitude_shaping`` turns into the airframe's roll
  and pitch as that autopilot's attitude controller does; the thrust follows its demand (with
  the tilt's boost) through the motors' lag.
- The airframe accelerates with its actual thrust vector, against linear rotor drag on the
  velocity relative to the air: a mean wind plus Dryden turbulence (``sitl_scripts.dryden``).
- The controller flies on the position estimate of ``source`` (``sitl_scripts.position_source``;
  None: the truth), so a GNSS's wander is the hover's wander.

A stand-in for testing a companion computer, not a flight stack. docs/capture-bench.md cites the
sources of every default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from payload_ctrl.vectors import Vec3
from sitl_scripts.attitude_shaping import (
    ARDUPILOT_SHAPING,
    PX4_SHAPING,
    AttitudeAxis,
    ShapingParams,
    sqrt_controller,
)
from sitl_scripts.dryden import DrydenGusts
from sitl_scripts.position_source import PositionSource

G_M_S2 = 9.80665
MOTOR_TAU_S = 0.025
"""The motors' thrust lag (s): PX4-gazebo-models x500 ``timeConstantDown`` (0.0125 s up)."""
PATH_END_M = 0.3
"""Within this of its setpoint the shaped path is taken as arrived (m)."""
DRAG_1_S = 0.35
"""Linear rotor drag (1/s) on the velocity relative to the air (an airframe's, not a setting)."""
GUIDED_TIMEOUT_S = 3.0
"""ArduPilot GUID_TIMEOUT default (s): a steered target's velocity stops being flown (the target
stops moving on) this long after the last message (``ModeGuided::get_timeout_ms``)."""


@dataclass
class Wind:
    """Mean wind plus Dryden gusts (m/s, NED) at ``altitude_m``, seeded.

    ``gust_sigma_m_s`` is the horizontal intensity (sigma_u = sigma_v); the vertical is the
    handbook's share of it at that altitude; the gusts are carried past at the mean's speed.
    """

    mean_m_s: Vec3 = (0.0, 0.0, 0.0)
    gust_sigma_m_s: float = 0.0
    altitude_m: float = 5.0
    seed: int = 1
    gusts: DrydenGusts = field(init=False)
    _heading: tuple[float, float] = field(init=False)

    def __post_init__(self) -> None:
        m = self.mean_m_s
        speed = math.hypot(m[0], m[1])
        self.gusts = DrydenGusts(self.gust_sigma_m_s, self.altitude_m, speed, self.seed)
        self._heading = (m[0] / speed, m[1] / speed) if speed > 0.0 else (1.0, 0.0)

    def step(self, dt: float) -> Vec3:
        """Advance the gusts by ``dt``; the wind (m/s, NED) now."""
        m = self.mean_m_s
        if self.gust_sigma_m_s <= 0.0:
            return m
        u, v, w = self.gusts.step(dt)
        c, s = self._heading
        return (m[0] + c * u - s * v, m[1] + s * u + c * v, m[2] + w)


@dataclass(frozen=True)
class HoldGains:
    """One autopilot's position controller at its defaults (1/s, m/s, m/s^2, rad)."""

    name: str
    pos_xy_p: float
    vel_xy_p: float
    vel_xy_i: float
    vel_xy_d: float
    pos_z_p: float
    vel_z_p: float
    vel_z_i: float
    speed_xy_m_s: float
    speed_up_m_s: float
    speed_down_m_s: float
    accel_xy_m_s2: float
    """The path's acceleration (WPNAV_ACCEL / MPC_ACC_HOR)."""
    jerk_m_s3: float
    """The path's jerk (PSC_JERK_XY / MPC_JERK_AUTO): with the acceleration it sets the path's
    gain, jerk / acceleration (1/s), as AP_Math ``shape_pos_vel_accel`` does."""
    tilt_max_rad: float
    sqrt_position: bool
    """ArduPilot shapes the position error with ``sqrt_controller``; PX4's is a plain P."""
    shaping: ShapingParams
    carries_target: bool
    """A steered target (position and velocity) moves on at its velocity between messages:
    ArduPilot GUIDED's ``posvelaccel_control_run`` hands the target to AC_PosControl
    ``input_pos_vel_accel_xy``/``_z``, which advance it by its velocity each loop
    (``update_pos_vel_accel``) until GUID_TIMEOUT passes without a new one, and shape a path to
    it. PX4 OFFBOARD hands the setpoint to mc_pos_control's PositionControl as it came
    (``setInputSetpoint``): neither carried nor shaped (a mission's waypoints still are, by
    FlightTaskAuto)."""


ARDUPILOT_HOLD = HoldGains(
    "ardupilot",
    pos_xy_p=1.0,  # PSC_POSXY_P
    vel_xy_p=2.0,  # PSC_VELXY_P
    vel_xy_i=1.0,  # PSC_VELXY_I
    vel_xy_d=0.5,  # PSC_VELXY_D
    pos_z_p=1.0,  # PSC_POSZ_P
    vel_z_p=5.0,  # PSC_VELZ_P
    vel_z_i=1.0,  # PSC_ACCZ_I, taken on the velocity error
    speed_xy_m_s=5.0,  # WPNAV_SPEED 500 cm/s (Copter 4.0; 1000 in later AC_WPNav)
    speed_up_m_s=2.5,  # WPNAV_SPEED_UP 250 cm/s
    speed_down_m_s=1.5,  # WPNAV_SPEED_DN 150 cm/s
    accel_xy_m_s2=2.5,  # WPNAV_ACCEL 250 cm/s^2
    jerk_m_s3=5.0,  # PSC_JERK_XY
    tilt_max_rad=math.radians(30.0),  # ANGLE_MAX 3000 cdeg
    sqrt_position=True,
    shaping=ARDUPILOT_SHAPING,
    carries_target=True,
)
PX4_HOLD = HoldGains(
    "px4",
    pos_xy_p=0.95,  # MPC_XY_P
    vel_xy_p=1.8,  # MPC_XY_VEL_P_ACC
    vel_xy_i=0.4,  # MPC_XY_VEL_I_ACC
    vel_xy_d=0.2,  # MPC_XY_VEL_D_ACC
    pos_z_p=1.0,  # MPC_Z_P
    vel_z_p=4.0,  # MPC_Z_VEL_P_ACC
    vel_z_i=2.0,  # MPC_Z_VEL_I_ACC
    speed_xy_m_s=5.0,  # MPC_XY_CRUISE
    speed_up_m_s=3.0,  # MPC_Z_VEL_MAX_UP
    speed_down_m_s=1.5,  # MPC_Z_VEL_MAX_DN
    accel_xy_m_s2=3.0,  # MPC_ACC_HOR
    jerk_m_s3=4.0,  # MPC_JERK_AUTO
    tilt_max_rad=math.radians(45.0),  # MPC_TILTMAX_AIR
    sqrt_position=False,
    shaping=PX4_SHAPING,
    carries_target=False,
)
HOLD_GAINS = {g.name: g for g in (ARDUPILOT_HOLD, PX4_HOLD)}


@dataclass
class Quadcopter:
    """State (NED, m, m/s, rad) and the autopilot's control; ``step`` advances both.

    On the ground (``landed``) it stays put until armed and given a setpoint above it.
    """

    position_m: Vec3 = (0.0, 0.0, 0.0)
    """The true position."""
    velocity_m_s: Vec3 = (0.0, 0.0, 0.0)
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    armed: bool = False
    landed: bool = True
    setpoint_m: Vec3 | None = None
    """Where the controller flies to, in the estimate's frame; None: hold the estimate."""
    setpoint_velocity_m_s: Vec3 = (0.0, 0.0, 0.0)
    """The setpoint's own velocity (a moving target's feed-forward, m/s), given by ``steer_to``:
    it holds while ``setpoint_m`` is the point it came with."""
    setpoint_accel_m_s2: Vec3 = (0.0, 0.0, 0.0)
    """The steered setpoint's acceleration (m/s^2), likewise: added to the position
    controller's acceleration demand, through the path's jerk limit on ArduPilot (AC_PosControl
    ``shape_pos_vel_accel_xy`` / ``_z``), as it came on PX4 (PositionControl adds
    ``trajectory_setpoint.acceleration`` to its velocity PID's output). The ``0.5 a t^2``
    ArduPilot's target also moves by between messages is left out (under 1 mm at 20 Hz)."""
    descent_m_s: float | None = None
    """When set, descend at this speed at the setpoint's x/y until on the ground (landing)."""
    wind: Wind = field(default_factory=Wind)
    gains: HoldGains = ARDUPILOT_HOLD
    source: PositionSource | None = None
    """The position estimate's error; None: the autopilot knows the truth."""
    rates_rad_s: Vec3 = (0.0, 0.0, 0.0)
    """Euler angle rates (roll, pitch, yaw) of the last step."""
    thrust_m_s2: float = G_M_S2
    """The motors' specific thrust now."""
    _steered_to: Vec3 | None = None
    _steered_age_s: float = 0.0
    _accel_ff: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    """The acceleration feed-forward flown now (m/s^2): ``setpoint_accel_m_s2`` through the
    jerk limit."""
    """Time since the last ``steer_to`` (s): past GUIDED_TIMEOUT_S the target stops moving on."""
    _roll: AttitudeAxis = field(init=False)
    _pitch: AttitudeAxis = field(init=False)
    _path: list[float] | None = None
    """The shaped path: north, east, down (m) and their rates (m/s)."""
    _path_accel: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    """The path's acceleration this step: the controller's feed-forward (m/s^2)."""
    _integral: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    _last_vel_error: tuple[float, float] | None = None
    _d_filtered: list[float] = field(default_factory=lambda: [0.0, 0.0])

    def __post_init__(self) -> None:
        self._roll = AttitudeAxis(self.gains.shaping, self.roll_rad)
        self._pitch = AttitudeAxis(self.gains.shaping, self.pitch_rad)
        self._roll.reset(self.roll_rad)
        self._pitch.reset(self.pitch_rad)
        if not self.landed:
            self.trim_for_wind()

    def trim_for_wind(self) -> None:
        """Start as a vehicle that has hovered in the mean wind: the velocity integrators hold
        the lean that cancels its drag (else the first seconds are the wind's onset)."""
        mean = self.wind.mean_m_s
        g = self.gains
        a_n, a_e = -DRAG_1_S * mean[0], -DRAG_1_S * mean[1]  # what cancels the drag
        self._integral[0], self._integral[1] = a_n / g.vel_xy_i, a_e / g.vel_xy_i
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        a_fwd, a_right = c * a_n + s * a_e, -s * a_n + c * a_e
        pitch = math.atan2(-a_fwd, G_M_S2)
        roll = math.atan2(a_right, math.hypot(a_fwd, G_M_S2))
        self._roll.reset(roll)
        self._pitch.reset(pitch)
        self.roll_rad, self.pitch_rad = roll, pitch

    @property
    def estimate_m(self) -> Vec3:
        """Where the autopilot believes it is (m, NED)."""
        return self.position_m if self.source is None else self.source.estimate(self.position_m)

    def hold_here(self) -> None:
        """Hold from now on where the vehicle stops: the position controller's target, as
        AC_PosControl's ``get_stopping_point_xy_cm`` (the estimate plus the position error, plus
        the target's stopping distance), or the estimate when it has none. A path in its last
        ``PATH_END_M`` stops at its end: an S-curve has reached its destination when the
        waypoint counts reached (AC_WPNav ``reached_wp_destination``), this path only nears it."""
        path, sp = self._path, self.setpoint_m
        if path is None:
            self.setpoint_m = self.estimate_m
        elif sp is not None and math.dist(path[:3], sp) < PATH_END_M:
            self.setpoint_m = sp
        else:
            a = self.gains.accel_xy_m_s2
            stop = [path[3 + i] * abs(path[3 + i]) / (2.0 * a) for i in range(3)]
            self.setpoint_m = (path[0] + stop[0], path[1] + stop[1], path[2] + stop[2])
        self.setpoint_velocity_m_s = (0.0, 0.0, 0.0)
        self.setpoint_accel_m_s2 = (0.0, 0.0, 0.0)
        self._steered_to = None  # a hold is not a steered target, even on the same point
        self.descent_m_s = None

    def steer_to(
        self, position_m: Vec3, velocity_m_s: Vec3, accel_m_s2: Vec3 = (0.0, 0.0, 0.0)
    ) -> None:
        """Fly to ``position_m`` (estimate frame) moving at ``velocity_m_s`` and accelerating at
        ``accel_m_s2``, as a position target (SET_POSITION_TARGET_LOCAL_NED) asks."""
        self.setpoint_m = self._steered_to = position_m
        self.setpoint_velocity_m_s = velocity_m_s
        self.setpoint_accel_m_s2 = accel_m_s2
        self.descent_m_s = None
        self._steered_age_s = 0.0

    def _carry_steered_target(self, dt: float) -> None:
        """ArduPilot (``carries_target``): the steered target moves on at its velocity."""
        sp = self.setpoint_m
        if not self.gains.carries_target or sp is None or sp != self._steered_to:
            return
        self._steered_age_s += dt
        v = self._feed_forward()
        self.setpoint_m = self._steered_to = (
            sp[0] + v[0] * dt,
            sp[1] + v[1] * dt,
            sp[2] + v[2] * dt,
        )

    def _steered(self) -> bool:
        """The steered target is the setpoint, and (ArduPilot) not past GUIDED_TIMEOUT_S."""
        if self.setpoint_m is None or self.setpoint_m != self._steered_to:
            return False
        return not (self.gains.carries_target and self._steered_age_s > GUIDED_TIMEOUT_S)

    def _feed_forward(self) -> Vec3:
        """The steered target's velocity while it is the setpoint (m/s); else zero."""
        return self.setpoint_velocity_m_s if self._steered() else (0.0, 0.0, 0.0)

    def _accel_feed_forward(self, dt: float) -> list[float]:
        """The steered target's acceleration (m/s^2, NED) as flown: through the path's jerk
        limits on ArduPilot (horizontal as a vector, AP_Math ``shape_accel_xy``; vertical
        ``shape_accel``, PSC_JERK_Z taken as the horizontal's 5 m/s^3), as it came on PX4; zero
        for any other setpoint."""
        want = self.setpoint_accel_m_s2 if self._steered() else (0.0, 0.0, 0.0)
        if not self.gains.carries_target:
            self._accel_ff = list(want)
            return self._accel_ff
        ff, step = self._accel_ff, self.gains.jerk_m_s3 * dt
        change = [want[0] - ff[0], want[1] - ff[1]]
        size = math.hypot(*change)
        scale = min(1.0, step / size) if size > 0.0 else 0.0
        self._accel_ff = [
            ff[0] + change[0] * scale,
            ff[1] + change[1] * scale,
            ff[2] + max(-step, min(step, want[2] - ff[2])),
        ]
        return self._accel_ff

    def distance_to(self, point_m: Vec3) -> float:
        """Distance (m) from the estimated position to ``point_m`` (the autopilot's view)."""
        return math.dist(self.estimate_m, point_m)

    def step(self, dt: float) -> None:
        """Advance by ``dt`` seconds (keep it at or below 0.01 s)."""
        wind = self.wind.step(dt)
        if self.source is not None:
            self.source.step(dt)
        if not self.armed or (self.landed and not self._wants_up()):
            self._on_ground()
            return
        self.landed = False
        a_n, a_e, a_d = self._acceleration_demand(dt)
        lift = G_M_S2 - a_d
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        a_fwd, a_right = c * a_n + s * a_e, -s * a_n + c * a_e
        pitch_want = math.atan2(-a_fwd, lift)
        roll_want = math.atan2(a_right, math.hypot(a_fwd, lift))
        roll0, pitch0 = self.roll_rad, self.pitch_rad
        self._roll.step(roll_want, dt)
        self._pitch.step(pitch_want, dt)
        self.roll_rad, self.pitch_rad = self._roll.angle_rad, self._pitch.angle_rad
        self.rates_rad_s = ((self.roll_rad - roll0) / dt, (self.pitch_rad - pitch0) / dt, 0.0)
        cr, sr = math.cos(self.roll_rad), math.sin(self.roll_rad)
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        thrust_want = max(0.0, lift) / max(0.5, cr * cp)  # the tilt's boost
        k = 1.0 - math.exp(-dt / MOTOR_TAU_S)
        self.thrust_m_s2 += k * (thrust_want - self.thrust_m_s2)
        t = self.thrust_m_s2
        v = self.velocity_m_s
        accel = (
            -t * (cr * sp * c + sr * s) - DRAG_1_S * (v[0] - wind[0]),
            -t * (cr * sp * s - sr * c) - DRAG_1_S * (v[1] - wind[1]),
            G_M_S2 - t * cr * cp - DRAG_1_S * (v[2] - wind[2]),
        )
        v = (v[0] + accel[0] * dt, v[1] + accel[1] * dt, v[2] + accel[2] * dt)
        p = self.position_m
        p = (p[0] + v[0] * dt, p[1] + v[1] * dt, p[2] + v[2] * dt)
        if p[2] >= 0.0 and v[2] >= 0.0:  # touched the ground going down
            self.position_m = (p[0], p[1], 0.0)
            self.landed = True
            self.descent_m_s = None
            self._on_ground()
            self.setpoint_m = self.estimate_m
            return
        self.position_m, self.velocity_m_s = p, v

    def _on_ground(self) -> None:
        self.velocity_m_s = (0.0, 0.0, 0.0)
        self.rates_rad_s = (0.0, 0.0, 0.0)
        self.roll_rad = self.pitch_rad = 0.0
        self._roll.reset()
        self._pitch.reset()
        self.thrust_m_s2 = G_M_S2
        self._integral = [0.0, 0.0, 0.0]
        self._path = None
        self._last_vel_error = None

    def _wants_up(self) -> bool:
        sp = self.setpoint_m
        return sp is not None and sp[2] < self.position_m[2] - 0.05 and self.descent_m_s is None

    def _shaped_path(self, target: Vec3, dt: float) -> tuple[Vec3, Vec3]:
        """The path's point and velocity this step: toward ``target`` (moving at the setpoint's
        velocity) within the speed and acceleration limits, stopping on it."""
        g = self.gains
        est = self.estimate_m
        ff = self._feed_forward()
        if (
            not g.carries_target
            and self.setpoint_m is not None
            and self.setpoint_m == self._steered_to
        ):
            self._path = [*target, *ff]  # OFFBOARD: the setpoint as it came, not shaped
            self._path_accel = [0.0, 0.0, 0.0]
            return target, ff
        if self._path is None:
            self._path = [*est, *self.velocity_m_s]
        path = self._path
        limits = (g.speed_xy_m_s, g.speed_xy_m_s, g.speed_down_m_s)
        for i in range(3):
            accel = g.accel_xy_m_s2
            gain = g.jerk_m_s3 / accel
            want = ff[i] + sqrt_controller(target[i] - path[i], gain, accel, dt)
            lo = -g.speed_up_m_s if i == 2 else -limits[i]
            want = max(lo, min(limits[i], want))
            change = max(-accel * dt, min(accel * dt, want - path[3 + i]))
            path[3 + i] += change
            path[i] += path[3 + i] * dt
            self._path_accel[i] = change / dt
        return (path[0], path[1], path[2]), (path[3], path[4], path[5])

    def _acceleration_demand(self, dt: float) -> Vec3:
        g = self.gains
        self._carry_steered_target(dt)
        sp = self.setpoint_m if self.setpoint_m is not None else self.estimate_m
        target, target_v = self._shaped_path(sp, dt)
        est = self.estimate_m
        v = self.velocity_m_s
        if self.descent_m_s is not None:  # land: over the spot first, then down
            over = math.hypot(sp[0] - est[0], sp[1] - est[1]) < 0.5
            target = (target[0], target[1], est[2])
            target_v = (target_v[0], target_v[1], self.descent_m_s if over else 0.0)
        accel_max = G_M_S2 * math.tan(g.tilt_max_rad)
        want_v = []
        for i in range(2):
            error = target[i] - est[i]
            if g.sqrt_position:
                correction = sqrt_controller(error, g.pos_xy_p, accel_max, dt)
            else:
                correction = g.pos_xy_p * error
            want_v.append(target_v[i] + correction)
        vel_error = (want_v[0] - v[0], want_v[1] - v[1])
        if self._last_vel_error is not None:  # the D term on a 5 Hz filtered derivative
            alpha = 1.0 - math.exp(-dt * 2.0 * math.pi * 5.0)
            for i in range(2):
                raw = (vel_error[i] - self._last_vel_error[i]) / dt
                self._d_filtered[i] += alpha * (raw - self._d_filtered[i])
        self._last_vel_error = vel_error
        out = []
        accel_ff = self._accel_feed_forward(dt)
        i_max = accel_max / g.vel_xy_i  # the I term alone up to the lean's acceleration
        steady = math.hypot(self._path_accel[0], self._path_accel[1]) < 0.1
        for i in range(2):
            if steady:  # the I term takes the disturbance, not the lag behind a turning path
                self._integral[i] = max(-i_max, min(i_max, self._integral[i] + vel_error[i] * dt))
            out.append(
                self._path_accel[i]
                + accel_ff[i]
                + g.vel_xy_p * vel_error[i]
                + g.vel_xy_i * self._integral[i]
                + g.vel_xy_d * self._d_filtered[i]
            )
        horizontal = math.hypot(out[0], out[1])
        if horizontal > accel_max:
            out = [a * accel_max / horizontal for a in out]
        want_vz = target_v[2] + g.pos_z_p * (target[2] - est[2])
        want_vz = max(-g.speed_up_m_s, min(g.speed_down_m_s, want_vz))
        if self.descent_m_s is not None:
            want_vz = target_v[2]
        error_z = want_vz - v[2]
        self._integral[2] = max(-2.0, min(2.0, self._integral[2] + error_z * dt))
        a_d = (
            self._path_accel[2] + accel_ff[2] + g.vel_z_p * error_z + g.vel_z_i * self._integral[2]
        )
        a_d = max(-0.8 * G_M_S2, min(0.8 * G_M_S2, a_d))
        return (out[0], out[1], a_d)
