"""The core's status snapshot (``ControllerStatus``) and the magnet's angle to gravity in it."""

from __future__ import annotations

import math
from dataclasses import dataclass

from payload_ctrl.core.events import ArmState, MagnetState, Refusal
from payload_ctrl.vectors import Vec3


def ground_angle_rad(q: Vec3, gravity: Vec3) -> float:
    """The corrected ground angle ``phi_c`` (rad, [0, pi]) at joints ``q`` (rad): the angle
    between the last link and ``gravity`` (unit vector, arm frame); see kinematics.choice."""
    t1, t2, t3 = q
    c23 = math.cos(t2 + t3)
    u = (math.cos(t1) * c23, math.sin(t1) * c23, math.sin(t2 + t3))
    dot = sum(a * b for a, b in zip(u, gravity, strict=True))
    return math.acos(max(-1.0, min(1.0, dot)))


@dataclass(frozen=True, slots=True)
class ControllerStatus:
    """A snapshot of the core's state for status messages (SI units; NaN for unknown)."""

    arm_state: ArmState
    magnet: MagnetState
    measured_q: Vec3
    goal_q: Vec3
    end_effector_m: Vec3
    phi_c_rad: float
    holding: bool
    intercepting: bool
    hold_frozen: bool
    grab_missed: bool
    on_target: bool
    """The intercept steadily on its target (``Tracker.steadily_on_target``): a grab's cue."""
    attitude_fresh: bool
    attitude_age_s: float
    position_fresh: bool
    tilt_rad: float
    roll_rad: float
    pitch_rad: float
    board_alive: bool
    board_age_s: float
    board_boot_count: int
    servo_errors: tuple[int, int, int]
    active_request: int
    refusals: dict[Refusal, int]
    board_refusals: int
    servo_error_onsets: int
    """Times a servo began reporting an error (each servo counted from no error to error)."""
    commands_sent: int
    commands_replaced: int
    commands_resent: int
    attitude_accepted: int
    attitude_dropped: int
    targets_dropped: int
