"""Small pure conversions between MAVLink representations and SI values."""

from __future__ import annotations

import math


def quaternion_to_euler(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad, ZYX aerospace order) of the rotation quaternion ``(w, x, y, z)``.

    The quaternion rotates body to NED (MAVLink ATTITUDE_QUATERNION ``q1..q4`` = ``w, x, y, z``).
    It need not be normalised; pitch is clamped at +-pi/2 when rounding pushes ``sin`` past 1.

    Returns
    -------
    tuple of float
        ``(roll, pitch, yaw)`` in rad; roll and yaw in [-pi, pi], pitch in [-pi/2, pi/2].
        All NaN when the quaternion is zero or not finite.
    """
    n2 = w * w + x * x + y * y + z * z
    if not (math.isfinite(n2) and n2 > 0.0):
        return (math.nan, math.nan, math.nan)
    s = 2.0 / n2
    roll = math.atan2(s * (w * x + y * z), 1.0 - s * (x * x + y * y))
    sin_pitch = s * (w * y - z * x)
    pitch = math.asin(max(-1.0, min(1.0, sin_pitch)))
    yaw = math.atan2(s * (w * z + x * y), 1.0 - s * (y * y + z * z))
    return (roll, pitch, yaw)


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Unit quaternion ``(w, x, y, z)`` of roll, pitch, yaw (rad, ZYX order): the inverse."""
    cr, sr = math.cos(roll / 2.0), math.sin(roll / 2.0)
    cp, sp = math.cos(pitch / 2.0), math.sin(pitch / 2.0)
    cy, sy = math.cos(yaw / 2.0), math.sin(yaw / 2.0)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )
