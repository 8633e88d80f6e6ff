"""Frames and the level-flight correction: gravity in the arm frame, level-frame targets.

Body frame: FRD (MAV_FRAME_BODY_FRD). Level frame: origin at the arm base, Z along gravity, X along
the vehicle's heading (yaw removed). With roll ``r`` and pitch ``p`` the level-to-body rotation is
``R = Rx(r)^T Ry(p)^T``, so gravity in the body frame is ``(-sin p, sin r cos p, cos r cos p)``.
The arm is mounted in the body with a rotation ``R_mount`` (arm axes in body axes) and an offset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from payload_ctrl.vectors import Vec3

Mat3 = tuple[Vec3, Vec3, Vec3]

LEVEL_GRAVITY: Vec3 = (0.0, 0.0, 1.0)
"""Unit gravity in the arm frame in level flight with the default mount (Z down)."""
IDENTITY: Mat3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


class Frame(Enum):
    """Frames a target may be given in (relative to the arm base)."""

    BODY = "body"
    LEVEL = "level"


def rotation_rpy(roll: float, pitch: float, yaw: float) -> Mat3:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` (rad): maps vectors of a frame so rotated into the parent."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (
        (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        (-sp, cp * sr, cp * cr),
    )


def mat_vec(m: Mat3, v: Vec3) -> Vec3:
    """``m @ v``."""
    return (
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    )


def mat_t_vec(m: Mat3, v: Vec3) -> Vec3:
    """``m.T @ v``."""
    return (
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    )


@dataclass(frozen=True, slots=True)
class Mount:
    """Pose of the arm base in the vehicle body frame: ``p_body = rotation @ p_arm + offset_m``."""

    offset_m: Vec3 = (0.0, 0.0, 0.0)
    rotation: Mat3 = IDENTITY

    @classmethod
    def from_rpy(cls, offset_m: Vec3, roll: float, pitch: float, yaw: float) -> Mount:
        """Mount from an offset (m) and the arm's roll, pitch, yaw (rad) in the body frame."""
        return cls(offset_m, rotation_rpy(roll, pitch, yaw))

    def body_to_arm(self, p_body: Vec3) -> Vec3:
        """A body-frame point (m, from the vehicle origin) in the arm base frame."""
        o = self.offset_m
        return mat_t_vec(self.rotation, (p_body[0] - o[0], p_body[1] - o[1], p_body[2] - o[2]))

    def vector_to_arm(self, v_body: Vec3) -> Vec3:
        """A body-frame direction in the arm base frame."""
        return mat_t_vec(self.rotation, v_body)


def gravity_in_body(roll: float, pitch: float) -> Vec3:
    """Unit gravity in the body frame for roll and pitch (rad)."""
    cp = math.cos(pitch)
    return (-math.sin(pitch), math.sin(roll) * cp, math.cos(roll) * cp)


def gravity_in_arm(roll: float, pitch: float, mount: Mount | None = None) -> Vec3:
    """Unit gravity in the arm base frame for the vehicle's roll and pitch (rad)."""
    g = gravity_in_body(roll, pitch)
    return g if mount is None else mount.vector_to_arm(g)


def level_to_body(v_level: Vec3, roll: float, pitch: float) -> Vec3:
    """A level-frame vector in the body frame: ``Rx(r)^T Ry(p)^T v`` (roll, pitch in rad)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    x, y, z = v_level
    # Ry(p)^T
    x1 = cp * x - sp * z
    z1 = sp * x + cp * z
    # Rx(r)^T
    return (x1, cr * y + sr * z1, -sr * y + cr * z1)


def body_to_level(v_body: Vec3, roll: float, pitch: float) -> Vec3:
    """Inverse of ``level_to_body``: ``Ry(p) Rx(r) v``."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    x, y, z = v_body
    y1 = cr * y - sr * z
    z1 = sr * y + cr * z
    return (cp * x + sp * z1, y1, -sp * x + cp * z1)


def level_to_arm(v_level: Vec3, roll: float, pitch: float, mount: Mount | None = None) -> Vec3:
    """A level-frame vector (relative to the arm base) in the arm base frame."""
    v = level_to_body(v_level, roll, pitch)
    return v if mount is None else mount.vector_to_arm(v)
