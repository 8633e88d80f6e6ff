"""The way the servos really go, simulated from what the board is sent (an oracle for path.py).

Each joint's goal is the tick the board's ``command_frame`` sends, its speed the Moving Speed
units it sends (0.111 RPM each, ``mcu_emulator.ax12``); each servo turns at that speed straight
to its goal tick and stops, as the emulated AX-12A's profile does.
"""

import numpy as np

from mcu_emulator.ax12 import SPEED_UNIT_RPM
from payload_ctrl.board.convert import joint_tick, speed_units
from payload_ctrl.kinematics import ArmModel, Box, forward_batch
from payload_ctrl.kinematics.path import synchronised_speeds
from payload_ctrl.vectors import Vec3

RAD_S_PER_UNIT = SPEED_UNIT_RPM * 2.0 * np.pi / 60.0


def servo_points(
    arm: ArmModel, q_from: Vec3, q_to: Vec3, speeds: Vec3 | None = None, n: int = 4001
) -> np.ndarray:
    """Joint 2, joint 3 and the end-effector (m), shape (n, 3, 3), along the servos' way from
    ``q_from`` to the board's goal ticks for ``q_to``, sent with ``speeds`` (rad/s; default
    ``synchronised_speeds``)."""
    if speeds is None:
        speeds = synchronised_speeds(arm, q_from, q_to)
    units = np.array([speed_units(v) for v in speeds], dtype=float)
    goal = np.asarray(goal_ticks_pose(arm, q_to))
    start = np.asarray(q_from, dtype=float)
    rate = units * RAD_S_PER_UNIT
    travel = goal - start
    end = float(np.max(np.abs(travel) / rate))
    arrivals = np.abs(travel) / rate
    t = np.union1d(np.linspace(0.0, end, n), arrivals)[:, None]
    q = start + np.sign(travel) * np.minimum(rate * t, np.abs(travel))
    return forward_batch(arm, q)


def goal_ticks_pose(arm: ArmModel, q: Vec3) -> Vec3:
    """Where the servos stop for a goal ``q`` (rad): the angles of the ticks the board sends."""
    j1, j2, j3 = arm.joints
    return (
        j1.tick_to_angle(joint_tick(j1, q[0])),
        j2.tick_to_angle(joint_tick(j2, q[1])),
        j3.tick_to_angle(joint_tick(j3, q[2])),
    )


def outside_by(points: np.ndarray, box: Box) -> float:
    """How far (m) the farthest point is outside ``box`` (< 0: all inside by that much)."""
    lo, hi = np.asarray(box.lo), np.asarray(box.hi)
    return float(np.max(np.maximum(lo - points, points - hi)))
