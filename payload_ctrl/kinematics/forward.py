"""Forward kinematics (thesis eq. 3.10 and 3.14): joint positions and DH frames.

``forward`` is the plain-float hot path; ``forward_batch`` the numpy form for arrays of poses;
``joint_frames`` multiplies the DH matrices of eq. 3.1-3.4 (slow, for checks and plots).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from payload_ctrl.kinematics.arm import ArmModel
from payload_ctrl.vectors import Vec3

FloatArray = npt.NDArray[np.float64]


class ArmPose(NamedTuple):
    """Points of the arm in the base frame (m): joint 2 axis, joint-3 centre, end-effector."""

    joint2: Vec3
    joint3: Vec3
    end_effector: Vec3


def forward(arm: ArmModel, q: Vec3) -> ArmPose:
    """Positions (m) of joint 2, joint 3 and the magnet for joint angles ``q`` (rad)."""
    t1, t2, t3 = q
    c1, s1 = math.cos(t1), math.sin(t1)
    a1, d1, a2, a3 = arm.lengths_m
    r3 = a1 + a2 * math.cos(t2)  # eq. 3.14
    z3 = d1 + a2 * math.sin(t2)
    r = r3 + a3 * math.cos(t2 + t3)  # eq. 3.10
    z = z3 + a3 * math.sin(t2 + t3)
    return ArmPose((a1 * c1, a1 * s1, d1), (r3 * c1, r3 * s1, z3), (r * c1, r * s1, z))


def end_effector_batch(arm: ArmModel, q: FloatArray) -> FloatArray:
    """End-effector positions, shape (..., 3) m, of joint angles ``q`` of shape (..., 3) rad."""
    return forward_batch(arm, q)[..., 2, :]


def forward_batch(arm: ArmModel, q: FloatArray) -> FloatArray:
    """Joint 2, joint 3 and end-effector positions, shape (..., 3, 3) m, for ``q`` (..., 3) rad.

    Axis -2 indexes the point (0 joint 2, 1 joint 3, 2 end-effector), axis -1 is x, y, z.
    """
    q = np.asarray(q, dtype=np.float64)
    t1, t2, t3 = q[..., 0], q[..., 1], q[..., 2]
    c1, s1 = np.cos(t1), np.sin(t1)
    r3 = arm.a1 + arm.a2 * np.cos(t2)
    z3 = arm.d1 + arm.a2 * np.sin(t2)
    r = r3 + arm.a3 * np.cos(t2 + t3)
    z = z3 + arm.a3 * np.sin(t2 + t3)
    out = np.empty((*q.shape[:-1], 3, 3))
    out[..., 0, 0] = arm.a1 * c1
    out[..., 0, 1] = arm.a1 * s1
    out[..., 0, 2] = arm.d1
    out[..., 1, 0] = r3 * c1
    out[..., 1, 1] = r3 * s1
    out[..., 1, 2] = z3
    out[..., 2, 0] = r * c1
    out[..., 2, 1] = r * s1
    out[..., 2, 2] = z
    return out


def dh_matrix(theta: float, d: float, a: float, alpha: float) -> FloatArray:
    """Standard DH transform Rz(theta) Tz(d) Tx(a) Rx(alpha), shape (4, 4)."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def joint_frames(arm: ArmModel, q: Vec3) -> list[FloatArray]:
    """Base-frame transforms (4, 4) of frames 0..3 (frame 3 is the end-effector) for ``q`` (rad)."""
    frames = [np.eye(4)]
    for joint, theta in zip(arm.joints, q, strict=True):
        frames.append(frames[-1] @ dh_matrix(theta, joint.d_m, joint.a_m, joint.alpha_rad))
    return frames
