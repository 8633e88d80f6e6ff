"""The arm description: DH geometry, travel limits, speed limits and joint-to-servo calibration.

Numbers are the thesis's (DH eq. 3.1-3.4, limits 2.2, speeds 4.2) in SI units. The AX-12A covers
300 degrees in 1024 ticks (0..1023, centre 512); a joint angle maps to a servo tick through its
calibration ``tick = zero_tick + sign * angle / TICK_RAD``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from payload_ctrl.errors import InvalidInputError

SERVO_TICKS = 1024
"""AX-12A goal/present position steps: 0..1023."""
SERVO_RANGE_RAD = math.radians(300.0)
"""AX-12A position range: 300 degrees over ticks 0..1023."""
TICK_RAD = SERVO_RANGE_RAD / (SERVO_TICKS - 1)
"""One AX-12A position tick in radians (0.29 degrees)."""
_TICK_EPS = 1e-6
"""Slack (ticks) for a limit that falls on a tick exactly."""
RPM_TO_RAD_S = 2.0 * math.pi / 60.0
SPEED_UNIT_RPM = 0.111
"""AX-12A Moving Speed: one unit is about 0.111 RPM (ROBOTIS e-Manual)."""
SPEED_UNIT_RAD_S = SPEED_UNIT_RPM * RPM_TO_RAD_S
"""One Moving Speed unit in rad/s: the board drives each servo at a whole number of them."""


@dataclass(frozen=True, slots=True)
class JointSpec:
    """One revolute joint: its DH row, travel and speed limits and servo calibration.

    Attributes
    ----------
    alpha_rad, a_m, d_m:
        DH parameters (theta is the joint variable).
    min_rad, max_rad:
        Travel limits of the mechanism (thesis 2.2).
    max_speed_rad_s:
        Speed limit the firmware sets on the servo (thesis 4.2).
    servo_id:
        Dynamixel id of the servo driving this joint.
    zero_tick:
        Servo tick at joint angle 0 (512 = servo centre).
    sign:
        +1 when the servo turns with the joint, -1 when mounted the other way.
    """

    alpha_rad: float
    a_m: float
    d_m: float
    min_rad: float
    max_rad: float
    max_speed_rad_s: float
    servo_id: int
    zero_tick: float = 512.0
    sign: int = 1
    limits_rad: tuple[float, float] = field(init=False, repr=False, compare=False)
    """``effective_limits_rad()``, cached."""
    tick_window: tuple[int, int] = field(init=False, repr=False, compare=False)
    """The servo ticks (low, high) whose joint angles lie inside ``limits_rad``, cached."""

    def __post_init__(self) -> None:
        for name in ("alpha_rad", "a_m", "d_m", "min_rad", "max_rad", "zero_tick"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise InvalidInputError(f"servo {self.servo_id}: {name} = {value} is not finite")
        s_lo, s_hi = self.servo_range_rad()
        lo_rad, hi_rad = max(self.min_rad, s_lo), min(self.max_rad, s_hi)
        object.__setattr__(self, "limits_rad", (lo_rad, hi_rad))
        a = self.zero_tick + self.sign * lo_rad / TICK_RAD
        b = self.zero_tick + self.sign * hi_rad / TICK_RAD
        lo, hi = min(a, b), max(a, b)
        window = (
            max(0, math.ceil(lo - _TICK_EPS)),
            min(SERVO_TICKS - 1, math.floor(hi + _TICK_EPS)),
        )
        object.__setattr__(self, "tick_window", window)

    def servo_range_rad(self) -> tuple[float, float]:
        """Joint angles (rad) at servo ticks 0 and 1023, ordered low to high."""
        lo = (0.0 - self.zero_tick) * TICK_RAD * self.sign
        hi = (SERVO_TICKS - 1 - self.zero_tick) * TICK_RAD * self.sign
        return (lo, hi) if lo <= hi else (hi, lo)

    def effective_limits_rad(self) -> tuple[float, float]:
        """Travel limits intersected with the servo's 300-degree range (SPEC decision)."""
        return self.limits_rad

    def angle_to_tick(self, angle_rad: float) -> int:
        """Nearest servo tick for a joint angle; raises when outside 0..1023."""
        tick = round(self.zero_tick + self.sign * angle_rad / TICK_RAD)
        if not 0 <= tick <= SERVO_TICKS - 1:
            raise InvalidInputError(
                f"servo {self.servo_id}: {math.degrees(angle_rad):.2f} deg is tick {tick},"
                f" outside 0..{SERVO_TICKS - 1}"
            )
        return tick

    def goal_tick(self, angle_rad: float) -> int:
        """The Goal Position the board is sent for a joint angle: the nearest tick, kept inside
        ``tick_window`` when the angle is inside the limits; raises when outside 0..1023."""
        tick = self.angle_to_tick(angle_rad)
        lo_rad, hi_rad = self.limits_rad
        if lo_rad <= angle_rad <= hi_rad:
            lo, hi = self.tick_window
            tick = min(max(tick, lo), hi)
        return tick

    def tick_to_angle(self, tick: float) -> float:
        """Joint angle (rad) of a servo tick."""
        return (tick - self.zero_tick) * TICK_RAD * self.sign


@dataclass(frozen=True, slots=True)
class ArmModel:
    """The whole arm: three joints (base yaw, shoulder, elbow) and the parking pose.

    The base frame is the thesis's: origin where the joint-1 axis meets the bracket, X forward,
    Y right, Z down (MAV_FRAME_BODY_FRD axes).
    """

    joints: tuple[JointSpec, JointSpec, JointSpec]
    park_rad: tuple[float, float, float] = (0.0, math.pi / 2, -math.pi / 2)
    name: str = "thesis-3dof"
    limits: tuple[tuple[float, float], ...] = field(init=False, repr=False, compare=False)
    """Effective limits (rad) per joint, cached: the hot path reads them on every candidate."""
    inverse_speeds_s_rad: tuple[float, float, float] = field(init=False, repr=False, compare=False)
    """1 / max_speed_rad_s per joint, cached for travel times."""
    lengths_m: tuple[float, float, float, float] = field(init=False, repr=False, compare=False)
    """``(a1, d1, a2, a3)`` (m), cached: the hot paths unpack them in one step."""
    max_speeds_rad_s: tuple[float, float, float] = field(init=False, repr=False, compare=False)
    """Each joint's speed limit (rad/s), cached."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "limits", tuple(j.effective_limits_rad() for j in self.joints))
        for i, joint in enumerate(self.joints, start=1):
            if not (math.isfinite(joint.max_speed_rad_s) and joint.max_speed_rad_s > 0.0):
                raise InvalidInputError(f"joint {i}: speed limit must be positive")
        j1, j2, j3 = self.joints
        object.__setattr__(self, "lengths_m", (j1.a_m, j1.d_m, j2.a_m, j3.a_m))
        object.__setattr__(
            self, "max_speeds_rad_s", (j1.max_speed_rad_s, j2.max_speed_rad_s, j3.max_speed_rad_s)
        )
        object.__setattr__(
            self,
            "inverse_speeds_s_rad",
            (1.0 / j1.max_speed_rad_s, 1.0 / j2.max_speed_rad_s, 1.0 / j3.max_speed_rad_s),
        )
        for i, (lo, hi) in enumerate(self.limits, start=1):
            if not lo < hi:
                raise InvalidInputError(f"joint {i}: calibration leaves no travel ({lo}..{hi} rad)")

    @property
    def a1(self) -> float:
        return self.lengths_m[0]

    @property
    def d1(self) -> float:
        return self.lengths_m[1]

    @property
    def a2(self) -> float:
        return self.lengths_m[2]

    @property
    def a3(self) -> float:
        return self.lengths_m[3]

    def within_limits(self, q: tuple[float, float, float]) -> int:
        """0 when every joint is inside its effective limits, else the first bad joint (1..3)."""
        for i in range(3):
            lo, hi = self.limits[i]
            if not lo <= q[i] <= hi:
                return i + 1
        return 0

    def travel_time_s(
        self, q_from: tuple[float, float, float], q_to: tuple[float, float, float]
    ) -> float:
        """Time (s) to move all joints together, each at its own speed limit: the slowest joint."""
        w1, w2, w3 = self.inverse_speeds_s_rad
        return max(
            abs(q_to[0] - q_from[0]) * w1,
            abs(q_to[1] - q_from[1]) * w2,
            abs(q_to[2] - q_from[2]) * w3,
        )

    def with_joint(self, index: int, **changes: float | int) -> ArmModel:
        """A copy with joint ``index`` (0-based) changed, e.g. ``with_joint(0, zero_tick=500)``."""
        joints = list(self.joints)
        joints[index] = replace(joints[index], **changes)  # type: ignore[arg-type]
        return replace(self, joints=(joints[0], joints[1], joints[2]))


def default_arm() -> ArmModel:
    """The thesis arm: DH eq. 3.1-3.4, limits of 2.2, J1 10 RPM and J2/J3 15 RPM, servo ids 1-3."""
    deg = math.radians
    return ArmModel(
        joints=(
            JointSpec(math.pi / 2, 0.023, 0.056, deg(-180), deg(180), 10 * RPM_TO_RAD_S, 1),
            JointSpec(0.0, 0.150, 0.0, deg(0), deg(100), 15 * RPM_TO_RAD_S, 2),
            JointSpec(0.0, 0.100, 0.0, deg(-100), deg(100), 15 * RPM_TO_RAD_S, 3),
        )
    )
