"""Attitude conversions: quaternion to Euler angles, body rates to Euler-angle rates, wrapping.

Euler angles are the aerospace ZYX sequence MAVLink uses (ATTITUDE): the body-to-NED rotation is
``Rz(yaw) Ry(pitch) Rx(roll)``. Quaternions are Hamilton ``(w, x, y, z)`` of the same rotation, as
in ATTITUDE_QUATERNION and AUTOPILOT_STATE_FOR_GIMBAL_DEVICE. Angles in rad, rates in rad/s.
"""

from __future__ import annotations

import math

from payload_ctrl.errors import InvalidInputError
from payload_ctrl.vectors import Vec3

_PI = math.pi
_TWO_PI = 2.0 * math.pi
_LOCK_SIN = 1.0 - 1e-14
"""``|sin(pitch)|`` beyond which the quaternion's roll and yaw cannot be told apart."""
GIMBAL_LOCK_COS = 1e-3
"""Below this ``|cos(pitch)|`` (pitch within 0.06 deg of +-90 deg) roll and yaw rates are
undefined."""


def wrap_angle(angle: float) -> float:
    """Wrap an angle (rad) to [-pi, pi)."""
    return (angle + _PI) % _TWO_PI - _PI


def quaternion_to_euler(w: float, x: float, y: float, z: float) -> Vec3:
    """Roll, pitch, yaw (rad) of a Hamilton quaternion (normalised here).

    Parameters
    ----------
    w, x, y, z : float
        Quaternion of the body-to-NED rotation; any non-zero length.

    Returns
    -------
    tuple of float
        ``(roll, pitch, yaw)``: roll and yaw in [-pi, pi], pitch in [-pi/2, pi/2]. At pitch
        +-90 deg (gimbal lock) roll is 0 and yaw carries the rotation about the vertical.

    Raises
    ------
    InvalidInputError
        A component is not finite, or the quaternion has (nearly) zero length.
    """
    if not (math.isfinite(w) and math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise InvalidInputError(f"quaternion must be finite, got {(w, x, y, z)!r}")
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if norm < 1e-6:
        raise InvalidInputError(f"quaternion has no direction (length {norm!r})")
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    sin_pitch = 2.0 * (w * y - z * x)
    if abs(sin_pitch) > _LOCK_SIN:
        # Gimbal lock: only yaw -+ roll is defined; report roll 0 and the yaw of the same
        # rotation, from R01 = 2 (x y - w z) and R11 = 1 - 2 (x^2 + z^2).
        yaw = math.atan2(-2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z))
        return 0.0, math.copysign(0.5 * math.pi, sin_pitch), yaw
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(sin_pitch)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Hamilton quaternion ``(w, x, y, z)`` of ``Rz(yaw) Ry(pitch) Rx(roll)`` (rad), ``w >= 0``."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    if w < 0.0:
        return -w, -x, -y, -z
    return w, x, y, z


def body_rates_to_euler_rates(roll: float, pitch: float, p: float, q: float, r: float) -> Vec3:
    """Euler-angle rates (rad/s) from body angular rates ``p, q, r`` (rad/s, FRD) at an attitude.

    ``roll' = p + (q sin(roll) + r cos(roll)) tan(pitch)``,
    ``pitch' = q cos(roll) - r sin(roll)``,
    ``yaw' = (q sin(roll) + r cos(roll)) / cos(pitch)``.
    Within ``GIMBAL_LOCK_COS`` of pitch +-90 deg roll' and yaw' are NaN (undefined there).
    """
    sr, cr = math.sin(roll), math.cos(roll)
    cp = math.cos(pitch)
    pitch_rate = q * cr - r * sr
    if abs(cp) < GIMBAL_LOCK_COS:
        return math.nan, pitch_rate, math.nan
    turn = (q * sr + r * cr) / cp
    return p + turn * math.sin(pitch), pitch_rate, turn


def euler_rates_to_body_rates(
    roll: float, pitch: float, roll_rate: float, pitch_rate: float, yaw_rate: float
) -> Vec3:
    """Body angular rates ``p, q, r`` (rad/s, FRD) from Euler-angle rates at an attitude.

    ``p = roll' - yaw' sin(pitch)``, ``q = pitch' cos(roll) + yaw' sin(roll) cos(pitch)``,
    ``r = -pitch' sin(roll) + yaw' cos(roll) cos(pitch)``: the inverse of
    ``body_rates_to_euler_rates``.
    """
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    return (
        roll_rate - yaw_rate * sp,
        pitch_rate * cr + yaw_rate * sr * cp,
        -pitch_rate * sr + yaw_rate * cr * cp,
    )
