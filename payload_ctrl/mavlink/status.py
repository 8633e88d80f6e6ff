"""The arm status the MAVLink component publishes, as the core fills it."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntFlag

from payload_ctrl.core.events import ArmState, MagnetState
from payload_ctrl.vectors import NAN3, Vec3

"""Three unknown values."""


class PayloadStatusFlags(IntFlag):
    """Health and mode bits (the dialect's PAYLOAD_STATUS_FLAGS, value for value)."""

    NONE = 0
    BOARD_LINK_OK = 1
    ATTITUDE_OK = 2
    POSITION_OK = 4
    CONTROLLED = 8
    TRACKING = 16
    SERVO_ERROR = 32
    BOARD_FAULT = 64
    SIGNING_REQUIRED = 128
    GRAB_MISSED = 256
    ON_TARGET = 512


@dataclass(frozen=True, slots=True)
class ArmStatusSnapshot:
    """What the core knows about the arm, handed to the MAVLink component to publish.

    The component adds what only it knows: who holds control (``CONTROLLED`` and the controller's
    ids), ``SIGNING_REQUIRED``, the refusals it made itself (bad parameters, not in control), the
    latest refusal reason and the link drop count.

    Attributes
    ----------
    arm_state
        Arm state machine state.
    joints_rad
        Measured joint angles J1, J2, J3 (rad); NaN when unknown.
    goal_joints_rad
        Goal joint angles (rad); NaN when there is no goal.
    end_effector_m
        Magnet position in the arm base frame, BODY_FRD (m).
    phi_c_rad
        Corrected ground angle in force (rad).
    magnet
        Magnet state as the board reports it.
    flags
        Health bits the core knows (board link, attitude, position, tracking, faults).
    refusal_count
        Requests and targets the core refused since start.
    error_count
        Board and servo errors since start.
    board_age_s
        Age of the latest board status (s); ``inf`` when none yet.
    attitude_age_s
        Age of the latest vehicle attitude (s); ``inf`` when none yet.
    roll_rad, pitch_rad
        The filtered vehicle attitude the level frame is turned with (rad); NaN when stale or
        absent.
    """

    arm_state: ArmState = ArmState.BOOTING
    joints_rad: Vec3 = NAN3
    goal_joints_rad: Vec3 = NAN3
    end_effector_m: Vec3 = NAN3
    phi_c_rad: float = math.nan
    magnet: MagnetState = MagnetState.UNKNOWN
    flags: PayloadStatusFlags = PayloadStatusFlags.NONE
    refusal_count: int = 0
    error_count: int = 0
    board_age_s: float = math.inf
    attitude_age_s: float = math.inf
    roll_rad: float = math.nan
    pitch_rad: float = math.nan
