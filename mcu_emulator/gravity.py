"""Gravity on the arm's joints 2 and 3, as loads on their servos.

With Z down (docs/kinematics.md), link 2 points along ``(cos t1 cos t2, sin t1 cos t2, sin t2)``
and the last link along ``(.. cos(t2 + t3), .. sin(t2 + t3))``, so gravity turns both towards
pointing down (growing t2 and t2 + t3) with the horizontal reach as the lever arm:

- joint 3: ``g m_ee a3 cos(t2 + t3)``;
- joint 2: ``g (m_j3 a2 cos t2 + m_ee (a2 cos t2 + a3 cos(t2 + t3)))``.

Masses (not in the thesis; assumed): the joint-3 servo with its bracket 0.065 kg (an AX-12A
is 54.6 g, ROBOTIS e-Manual), the EPM with its mount 0.060 kg. Loads are fractions of the AX-12A's
1.5 N m stall torque, in the servo's tick direction (the joint calibration's sign).
"""

from __future__ import annotations

import math

from payload_ctrl.kinematics.arm import ArmModel

G = 9.81
JOINT3_MASS_KG = 0.065
END_EFFECTOR_MASS_KG = 0.060
STALL_TORQUE_NM = 1.5


def servo_loads(arm: ArmModel, ticks: tuple[float, float, float]) -> tuple[float, float, float]:
    """Gravity's torque on servos 1..3 at these horn positions, fractions of the stall torque
    (+ = towards higher ticks)."""
    _, j2, j3 = arm.joints
    t2 = j2.tick_to_angle(ticks[1])
    t3 = j3.tick_to_angle(ticks[2])
    reach3 = arm.a3 * math.cos(t2 + t3)
    tau3 = G * END_EFFECTOR_MASS_KG * reach3
    tau2 = G * (
        JOINT3_MASS_KG * arm.a2 * math.cos(t2)
        + END_EFFECTOR_MASS_KG * (arm.a2 * math.cos(t2) + reach3)
    )
    return (
        0.0,  # joint 1 turns about the vertical: gravity has no lever on it
        j2.sign * tau2 / STALL_TORQUE_NM,
        j3.sign * tau3 / STALL_TORQUE_NM,
    )
