"""Inverse kinematics of the thesis arm (eq. 3.15-3.25): up to four solutions.

Two branches of the base angle and two elbows each::

    h = z - d1,  rho = sqrt(x^2 + y^2)
    branch A: t1 = atan2(y, x),    d =  rho - a1
    branch B: t1 = atan2(-y, -x),  d = -(rho + a1)
    e     = sqrt(d^2 + h^2)                       (eq. 3.24 prints sqrt(d1 + h^2): a typo)
    beta  = acos((a2^2 + a3^2 - e^2) / (2 a2 a3))
    gamma = acos((a2^2 + e^2 - a3^2) / (2 e a2))
    alpha = atan2(h, d)
    elbow "-": [t1, alpha + gamma, beta - pi];  elbow "+": [t1, alpha - gamma, pi - beta]

A branch whose acos argument leaves [-1, 1] is out of reach and gives no solution (never NaN).
On the joint-1 axis (x = y = 0) t1 is free: branch A takes ``t1_hint`` (the last t1, so that
joint 1 need not move) and branch B the opposite direction.
"""

from __future__ import annotations

import math
from enum import Enum
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from payload_ctrl.kinematics.arm import ArmModel
from payload_ctrl.vectors import Vec3

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

AXIS_EPS_M = 1e-12
"""Below this distance (m) from the joint-1 axis the target counts as on it (t1 is free)."""
ACOS_SLACK = 1e-12
"""acos arguments within this of +-1 are rounding at the edge of reach and are clamped."""
_PI = math.pi
_TWO_PI = 2.0 * math.pi


class Branch(Enum):
    """Base-angle branch: A faces the target, B reaches over the joint-1 axis."""

    A = "A"
    B = "B"


class IkSolution(NamedTuple):
    """One IK solution: joint angles (rad), its branch and its elbow sign ('-' t3<=0, '+' t3>=0)."""

    q: Vec3
    branch: Branch
    elbow: str

    @property
    def label(self) -> str:
        """Short name such as 'A-' or 'B+'."""
        return self.branch.value + self.elbow


def _wrap_pi(angle: float) -> float:
    """Wrap to (-pi, pi]."""
    if angle <= -_PI:
        return angle + _TWO_PI
    if angle > _PI:
        return angle - _TWO_PI
    return angle


def inverse(arm: ArmModel, x: float, y: float, z: float, t1_hint: float = 0.0) -> list[IkSolution]:
    """All IK solutions (rad) for a magnet position (m, base frame), in the order A-, A+, B-, B+.

    Returns an empty list when the point is out of reach. Inputs must be finite (the caller checks:
    see ``choice.choose_solution``).
    """
    return [
        IkSolution((t1, t2, t3), _BRANCH_OF[label], label[1])
        for t1, t2, t3, label in solve_raw(arm, x, y, z, t1_hint)
    ]


_BRANCH_OF = {"A-": Branch.A, "A+": Branch.A, "B-": Branch.B, "B+": Branch.B}


def solve_raw(
    arm: ArmModel, x: float, y: float, z: float, t1_hint: float = 0.0
) -> list[tuple[float, float, float, str]]:
    """``inverse`` as plain tuples ``(t1, t2, t3, label)``: the hot path of the solution choice."""
    a1, d1, a2, a3 = arm.lengths_m
    h = z - d1
    rho = math.sqrt(x * x + y * y)
    t1a = _wrap_pi(t1_hint if rho < AXIS_EPS_M else math.atan2(y, x))
    t1b = _wrap_pi(t1a + _PI)
    out: list[tuple[float, float, float, str]] = []
    a2sq_a3sq = a2 * a2 + a3 * a3
    a2sq_m_a3sq = a2 * a2 - a3 * a3
    two_a2a3 = 2.0 * a2 * a3
    for t1, d, minus, plus in ((t1a, rho - a1, "A-", "A+"), (t1b, -(rho + a1), "B-", "B+")):
        e_sq = d * d + h * h
        cos_beta = (a2sq_a3sq - e_sq) / two_a2a3
        if cos_beta > 1.0:
            if cos_beta > 1.0 + ACOS_SLACK:
                continue
            cos_beta = 1.0
        elif cos_beta < -1.0:
            if cos_beta < -1.0 - ACOS_SLACK:
                continue
            cos_beta = -1.0
        e = math.sqrt(e_sq)
        if e < AXIS_EPS_M:
            continue
        cos_gamma = (a2sq_m_a3sq + e_sq) / (2.0 * e * a2)
        if cos_gamma > 1.0:
            if cos_gamma > 1.0 + ACOS_SLACK:
                continue
            cos_gamma = 1.0
        elif cos_gamma < -1.0:
            if cos_gamma < -1.0 - ACOS_SLACK:
                continue
            cos_gamma = -1.0
        beta = math.acos(cos_beta)
        gamma = math.acos(cos_gamma)
        alpha = math.atan2(h, d)
        out.append((t1, alpha + gamma, beta - _PI, minus))
        out.append((t1, alpha - gamma, _PI - beta, plus))
    return out


def inverse_batch(
    arm: ArmModel, points: FloatArray, t1_hint: float | FloatArray = 0.0
) -> tuple[FloatArray, BoolArray]:
    """IK for many targets at once.

    Parameters
    ----------
    points:
        Shape (N, 3), magnet positions (m) in the base frame.
    t1_hint:
        Scalar or shape (N,), t1 (rad) used for targets on the joint-1 axis.

    Returns
    -------
    q:
        Shape (N, 4, 3) joint angles (rad), solutions in the order A-, A+, B-, B+; NaN where none.
    ok:
        Shape (N, 4) bool, True where the solution exists.
    """
    p = np.asarray(points, dtype=np.float64)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    a1, d1, a2, a3 = arm.lengths_m
    n = p.shape[0]
    h = z - d1
    rho = np.hypot(x, y)
    t1a = np.where(rho < AXIS_EPS_M, t1_hint, np.arctan2(y, x))
    t1a = np.where(t1a <= -_PI, t1a + _TWO_PI, np.where(t1a > _PI, t1a - _TWO_PI, t1a))
    t1b = t1a + _PI
    t1b = np.where(t1b > _PI, t1b - _TWO_PI, t1b)
    q = np.empty((n, 4, 3))
    ok = np.empty((n, 4), dtype=np.bool_)
    h_sq = h * h
    for k, (t1, d) in enumerate(((t1a, rho - a1), (t1b, -(rho + a1)))):
        e_sq = d * d + h_sq
        cos_beta = (a2 * a2 + a3 * a3 - e_sq) / (2.0 * a2 * a3)
        e = np.sqrt(e_sq)
        with np.errstate(divide="ignore", invalid="ignore"):
            cos_gamma = (a2 * a2 - a3 * a3 + e_sq) / (2.0 * e * a2)
        good = (
            (np.abs(cos_beta) <= 1.0 + ACOS_SLACK)
            & (np.abs(cos_gamma) <= 1.0 + ACOS_SLACK)
            & (e >= AXIS_EPS_M)
        )
        beta = np.arccos(np.clip(cos_beta, -1.0, 1.0))
        gamma = np.arccos(np.clip(np.nan_to_num(cos_gamma), -1.0, 1.0))
        alpha = np.arctan2(h, d)
        nan = np.where(good, 0.0, np.nan)
        i = 2 * k
        q[:, i, 0] = t1 + nan
        q[:, i, 1] = alpha + gamma + nan
        q[:, i, 2] = beta - _PI + nan
        q[:, i + 1, 0] = t1 + nan
        q[:, i + 1, 1] = alpha - gamma + nan
        q[:, i + 1, 2] = _PI - beta + nan
        ok[:, i] = good
        ok[:, i + 1] = good
    return q, ok
