"""How an autopilot turns a lean-angle demand into the vehicle's roll or pitch, per axis.

- ArduPilot (AC_AttitudeControl, Copter defaults): the demand is shaped into a target angle
  whose rate comes from AP_Math ``sqrt_controller`` on the angle error with gain 1 / ATC_INPUT_TC
  (0.15 s) and second-order limit ATC_ACCEL_R/P_MAX (110000 cdeg/s^2 = 19.2 rad/s^2), the rate
  then limited to ATC_RATE_R/P_MAX (0: no limit) and its change per step to ATC_ACCEL_*_MAX * dt
  (``input_shaping_angle`` / ``input_shaping_ang_vel``). The rate demand is that target rate plus
  ``sqrt_controller`` on (target - attitude) with ATC_ANG_RLL/PIT_P (4.5) and the limit
  ATC_ACCEL_*_MAX / 2 within 40..720 deg/s^2 (``update_ang_vel_target_from_att_error``).
- PX4 (mc_att_control, defaults): rate demand MC_ROLL_P / MC_PITCH_P (6.5) times the angle
  error, limited to MC_ROLLRATE_MAX / MC_PITCHRATE_MAX (220 deg/s); no acceleration shaping.

Both then reach the airframe through the rate loop and the motors: the body rate follows the
rate demand as a first-order lag of ``rate_tau_s`` (the motors' spin-up, plus the rate PID),
with the angular acceleration the motors can give limited to ``max_accel_rad_s2``.
docs/capture-bench.md "The vehicle it flies" cites the sources.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

ARDUPILOT_INPUT_TC_S = 0.15
"""ATC_INPUT_TC default (AC_ATTITUDE_CONTROL_INPUT_TC_DEFAULT, Copter)."""
ARDUPILOT_ACCEL_RP_MAX_RAD_S2 = math.radians(110000.0 / 100.0)
"""ATC_ACCEL_R_MAX / ATC_ACCEL_P_MAX default (AC_ATTITUDE_CONTROL_ACCEL_RP_MAX_DEFAULT_CDSS)."""
ARDUPILOT_ANGLE_P = 4.5
"""ATC_ANG_RLL_P / ATC_ANG_PIT_P default (AC_ATTITUDE_CONTROL_ANGLE_P)."""
ARDUPILOT_RATE_RP_MAX_RAD_S = 0.0
"""ATC_RATE_R_MAX / ATC_RATE_P_MAX default: 0, no limit."""
ARDUPILOT_ACCEL_CONTROLLER_MIN_RAD_S2 = math.radians(40.0)
ARDUPILOT_ACCEL_CONTROLLER_MAX_RAD_S2 = math.radians(720.0)
"""AC_ATTITUDE_ACCEL_RP_CONTROLLER_MIN/MAX_RADSS: the bounds of the attitude error's limit."""
PX4_ANGLE_P = 6.5
"""MC_ROLL_P / MC_PITCH_P default."""
PX4_RATE_MAX_RAD_S = math.radians(220.0)
"""MC_ROLLRATE_MAX / MC_PITCHRATE_MAX default."""


def sqrt_controller(error: float, p: float, second_ord_lim: float, dt: float) -> float:
    """AP_Math ``sqrt_controller``: ``p * error`` near zero, ``sqrt(2 lim (|e| - lim / 2p^2))``
    beyond ``lim / p^2`` (so the rate it asks for can be stopped within ``second_ord_lim``), and
    never more than the error closes in one ``dt``."""
    if second_ord_lim <= 0.0:
        correction = error * p
    elif p == 0.0:
        correction = math.copysign(math.sqrt(2.0 * second_ord_lim * abs(error)), error)
    else:
        linear_dist = second_ord_lim / (p * p)
        if error > linear_dist:
            correction = math.sqrt(2.0 * second_ord_lim * (error - linear_dist / 2.0))
        elif error < -linear_dist:
            correction = -math.sqrt(2.0 * second_ord_lim * (-error - linear_dist / 2.0))
        else:
            correction = error * p
    if dt > 0.0:
        bound = abs(error) / dt
        correction = max(-bound, min(bound, correction))
    return correction


@dataclass(frozen=True)
class ShapingParams:
    """One autopilot's attitude shaping for a roll or pitch axis (rad, s)."""

    name: str
    angle_p: float
    rate_max_rad_s: float
    """0: no limit."""
    input_tc_s: float = 0.0
    """ArduPilot's input shaping time constant; 0: no input shaping (PX4)."""
    accel_max_rad_s2: float = 0.0
    """ArduPilot's ATC_ACCEL_*_MAX; 0: none."""
    rate_tau_s: float = 0.04
    """The rate loop and motors' time constant (s): the motors' own 0.0125 s up / 0.025 s down
    (PX4-gazebo-models x500 ``timeConstantUp/Down``) behind the rate PID."""
    max_accel_rad_s2: float = 100.0
    """The most angular acceleration the motors give (rad/s^2): an x500's 8.55 N rotors at
    0.174 m about an inertia of 0.0217 kg m^2, hover thrust taken off, give ~115."""


ARDUPILOT_SHAPING = ShapingParams(
    "ardupilot",
    ARDUPILOT_ANGLE_P,
    ARDUPILOT_RATE_RP_MAX_RAD_S,
    ARDUPILOT_INPUT_TC_S,
    ARDUPILOT_ACCEL_RP_MAX_RAD_S2,
)
PX4_SHAPING = ShapingParams("px4", PX4_ANGLE_P, PX4_RATE_MAX_RAD_S)


@dataclass
class AttitudeAxis:
    """One roll or pitch axis: the shaped target, and the vehicle's angle and rate (rad, rad/s)."""

    params: ShapingParams = ARDUPILOT_SHAPING
    angle_rad: float = 0.0
    rate_rad_s: float = 0.0
    target_rad: float = 0.0
    target_rate_rad_s: float = 0.0

    def reset(self, angle_rad: float = 0.0) -> None:
        """Level and still at ``angle_rad`` (on the ground)."""
        self.angle_rad = self.target_rad = angle_rad
        self.rate_rad_s = self.target_rate_rad_s = 0.0

    def rate_demand(self, demand_rad: float, dt: float) -> float:
        """Advance the target toward ``demand_rad`` by ``dt``; the rate asked for (rad/s)."""
        p = self.params
        if p.input_tc_s > 0.0:  # ArduPilot's input_shaping_angle
            desired = sqrt_controller(
                demand_rad - self.target_rad, 1.0 / max(p.input_tc_s, 0.01), p.accel_max_rad_s2, dt
            )
            if p.rate_max_rad_s > 0.0:
                desired = max(-p.rate_max_rad_s, min(p.rate_max_rad_s, desired))
            if p.accel_max_rad_s2 > 0.0:
                step = p.accel_max_rad_s2 * dt
                lo, hi = self.target_rate_rad_s - step, self.target_rate_rad_s + step
                desired = max(lo, min(hi, desired))
            self.target_rate_rad_s = desired
            self.target_rad += desired * dt
            lim = max(
                ARDUPILOT_ACCEL_CONTROLLER_MIN_RAD_S2,
                min(ARDUPILOT_ACCEL_CONTROLLER_MAX_RAD_S2, p.accel_max_rad_s2 / 2.0),
            )
            rate = self.target_rate_rad_s + sqrt_controller(
                self.target_rad - self.angle_rad, p.angle_p, lim, dt
            )
        else:  # PX4: P on the angle error, rate-limited
            self.target_rad, self.target_rate_rad_s = demand_rad, 0.0
            rate = p.angle_p * (demand_rad - self.angle_rad)
        if p.rate_max_rad_s > 0.0:
            rate = max(-p.rate_max_rad_s, min(p.rate_max_rad_s, rate))
        return rate

    def step(self, demand_rad: float, dt: float) -> float:
        """Fly ``dt`` toward the lean ``demand_rad``; the angular acceleration used (rad/s^2)."""
        p = self.params
        wanted = self.rate_demand(demand_rad, dt)
        accel = (wanted - self.rate_rad_s) * (1.0 - math.exp(-dt / p.rate_tau_s)) / dt
        accel = max(-p.max_accel_rad_s2, min(p.max_accel_rad_s2, accel))
        self.angle_rad += (self.rate_rad_s + 0.5 * accel * dt) * dt
        self.rate_rad_s += accel * dt
        return accel
