"""The droop docs/controller.md states ("The work region on the servos' way"): how much margin
the emulated AX-12A's compliance under gravity takes from a pose near a face of the region."""

import math

import numpy as np

from mcu_emulator.ax12 import Addr, Ax12
from mcu_emulator.gravity import servo_loads
from payload_ctrl.kinematics import default_arm, default_region, forward_batch

ARM = default_arm()
(BOX,) = default_region().allowed
STATED_M = 0.0014
"""The margin (m) the docs say droop can take at most."""


def _margin(points: np.ndarray) -> np.ndarray:
    lo, hi = np.asarray(BOX.lo), np.asarray(BOX.hi)
    margin: np.ndarray = np.min(np.minimum(points - lo, hi - points), axis=(1, 2))
    return margin


def test_droop_takes_at_most_the_stated_margin_from_a_pose_near_a_face():
    rng = np.random.default_rng(0)
    (l1, h1), (l2, h2), (l3, h3) = ARM.limits
    n = 200_000
    q = np.column_stack([rng.uniform(l1, h1, n), rng.uniform(l2, h2, n), rng.uniform(l3, h3, n)])
    before = _margin(forward_batch(ARM, q))
    q = q[(before >= 0.0) & (before < 0.01)]  # inside, within 10 mm of a face
    servo = Ax12()
    servo.table[Addr.TORQUE_ENABLE] = 1
    tick = math.radians(300.0 / 1023.0)
    droop = np.zeros_like(q)
    for k, pose in enumerate(q):
        ticks = tuple(
            j.zero_tick + j.sign * a / tick for j, a in zip(ARM.joints, pose, strict=True)
        )
        loads = servo_loads(ARM, ticks)
        droop[k] = [
            j.sign * servo.compliance_offset(load) * tick
            for j, load in zip(ARM.joints, loads, strict=True)
        ]
    lost = _margin(forward_batch(ARM, q)) - _margin(forward_batch(ARM, q + droop))
    assert 0.001 < lost.max() <= STATED_M
