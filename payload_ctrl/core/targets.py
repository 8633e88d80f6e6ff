"""Turning a target of any frame into the arm base frame, with the vehicle's attitude.

BODY_FRD targets are already in the arm base frame. LEVEL targets are rotated by roll and pitch
(and the mount rotation). LOCAL_NED targets are world points: the vehicle's position is subtracted
and the full attitude (yaw included) rotates the difference into the body, then into the arm frame.
"""

from __future__ import annotations

from payload_ctrl.core.events import TargetFrame
from payload_ctrl.kinematics.frames import Mount, level_to_arm, mat_t_vec, rotation_rpy
from payload_ctrl.vectors import Vec3


def level_target_to_arm(target_level: Vec3, roll: float, pitch: float, mount: Mount) -> Vec3:
    """A level-frame target (m, from the arm base) in the arm base frame."""
    return level_to_arm(target_level, roll, pitch, mount)


def ned_target_to_arm(
    target_ned: Vec3, vehicle_ned: Vec3, roll: float, pitch: float, yaw: float, mount: Mount
) -> Vec3:
    """A LOCAL_NED point (m) in the arm base frame, for the vehicle at ``vehicle_ned`` (m)."""
    d = (
        target_ned[0] - vehicle_ned[0],
        target_ned[1] - vehicle_ned[1],
        target_ned[2] - vehicle_ned[2],
    )
    d_body = mat_t_vec(rotation_rpy(roll, pitch, yaw), d)
    return mount.body_to_arm(d_body)


def needs_attitude(frame: TargetFrame) -> bool:
    """True for frames that can only be turned into the arm frame with a fresh attitude."""
    return frame is not TargetFrame.BODY_FRD
