"""The core's status as the MAVLink component publishes it."""

from __future__ import annotations

from payload_ctrl.core.events import ArmState
from payload_ctrl.core.status import ControllerStatus
from payload_ctrl.mavlink.status import ArmStatusSnapshot, PayloadStatusFlags


def arm_status_snapshot(status: ControllerStatus) -> ArmStatusSnapshot:
    """``ControllerStatus`` -> ``ArmStatusSnapshot`` (the component adds control and signing)."""
    flags = PayloadStatusFlags.NONE
    if status.board_alive:
        flags |= PayloadStatusFlags.BOARD_LINK_OK
    if status.attitude_fresh:
        flags |= PayloadStatusFlags.ATTITUDE_OK
    if status.position_fresh:
        flags |= PayloadStatusFlags.POSITION_OK
    if status.holding or status.intercepting:
        flags |= PayloadStatusFlags.TRACKING
    if any(status.servo_errors):
        flags |= PayloadStatusFlags.SERVO_ERROR
    if status.grab_missed:
        flags |= PayloadStatusFlags.GRAB_MISSED
    if status.on_target:
        flags |= PayloadStatusFlags.ON_TARGET
    if status.arm_state is ArmState.FAULT:
        flags |= PayloadStatusFlags.BOARD_FAULT
    return ArmStatusSnapshot(
        arm_state=status.arm_state,
        joints_rad=status.measured_q,
        goal_joints_rad=status.goal_q,
        end_effector_m=status.end_effector_m,
        phi_c_rad=status.phi_c_rad,
        magnet=status.magnet,
        flags=flags,
        refusal_count=sum(status.refusals.values()),
        error_count=status.board_refusals + status.servo_error_onsets,
        board_age_s=status.board_age_s,
        attitude_age_s=status.attitude_age_s,
        roll_rad=status.roll_rad,
        pitch_rad=status.pitch_rad,
    )
