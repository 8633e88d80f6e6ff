"""Board frames <-> the core's events, through the arm's joint calibration.

The wire carries servo ticks and AX-12A speed units (docs/board-protocol.md); the core speaks joint
radians and rad/s. This module is the one place that converts, using ``JointSpec.angle_to_tick``
and ``tick_to_angle`` of ``payload_ctrl.kinematics.arm``.
"""

from __future__ import annotations

import math

from payload_ctrl.board.protocol import (
    MAX_SEQ,
    MAX_UNITS,
    NO_POSITION,
    NO_SERVO_ID,
    ArmCommand,
    MagnetCommand,
    MagnetOp,
    MagnetReport,
    MsgId,
    RefusalReason,
    StatusBits,
)
from payload_ctrl.board.reports import InfoReport, RefusalReport, Report, StatusReport
from payload_ctrl.core.events import (
    BoardCommandOut,
    BoardFlags,
    BoardIdentity,
    BoardRefusal,
    BoardStatus,
    MagnetAction,
    MagnetCommandOut,
    MagnetState,
)
from payload_ctrl.errors import InvalidInputError
from payload_ctrl.kinematics.arm import SPEED_UNIT_RAD_S, ArmModel, JointSpec

MAX_SPEED_UNITS = MAX_UNITS
LOAD_FULL_SCALE = 1000.0
"""Wire load is per mille of the maximum torque."""

_MAGNET_OP = {
    MagnetAction.KEEP: MagnetOp.KEEP,
    MagnetAction.GRAB: MagnetOp.GRAB,
    MagnetAction.RELEASE: MagnetOp.RELEASE,
}
_BOARD_FLAG = {
    StatusBits.LIMIT_REFUSED: BoardFlags.LIMIT_REFUSED,
    StatusBits.SERVO_TIMEOUT: BoardFlags.SERVO_TIMEOUT,
    StatusBits.PARKING: BoardFlags.PARKING,
    StatusBits.SERVO_ERROR: BoardFlags.SERVO_ERROR,
    StatusBits.BROWNOUT_RESET: BoardFlags.BROWNOUT_RESET,
    StatusBits.MAGNET_PENDING: BoardFlags.MAGNET_PENDING,
    StatusBits.SERVO_SHUTDOWN: BoardFlags.SERVO_SHUTDOWN,
    StatusBits.TX_OVERFLOW: BoardFlags.TX_OVERFLOW,
}
"""The core's flag for each STATUS wire bit: the one table between the two."""


def _board_flags(bits: int) -> BoardFlags:
    flags = BoardFlags.NONE
    for bit, flag in _BOARD_FLAG.items():
        if bits & bit:
            flags |= flag
    return flags


_BOARD_FLAGS = tuple(_board_flags(bits) for bits in range(1 << len(_BOARD_FLAG)))
"""``_board_flags(bits)`` for every STATUS ``flags`` byte, looked up at every STATUS."""
_MAGNET_STATE = {
    MagnetReport.OFF: MagnetState.OFF,
    MagnetReport.MAGNETISING: MagnetState.MAGNETISING,
    MagnetReport.ON: MagnetState.ON,
    MagnetReport.DEMAGNETISING: MagnetState.DEMAGNETISING,
    MagnetReport.UNKNOWN: MagnetState.UNKNOWN,
}


def tick_window(joint: JointSpec) -> tuple[int, int]:
    """The servo ticks (low, high) whose joint angles lie inside the joint's effective limits."""
    return joint.tick_window


def board_limits(arm: ArmModel) -> tuple[tuple[int, int], tuple[int, int], tuple[int, int]]:
    """The board's own copy of the travel limits, in ticks per servo (from the arm's limits)."""
    j = arm.joints
    return tick_window(j[0]), tick_window(j[1]), tick_window(j[2])


def speed_units(speed_rad_s: float) -> int:
    """AX-12A moving-speed units (1..1023) for a joint speed (rad/s, > 0)."""
    if not math.isfinite(speed_rad_s) or speed_rad_s <= 0.0:
        raise InvalidInputError(f"joint speed {speed_rad_s} rad/s: need a finite speed > 0")
    units = max(1, round(speed_rad_s / SPEED_UNIT_RAD_S))
    if units > MAX_SPEED_UNITS:
        raise InvalidInputError(
            f"joint speed {speed_rad_s:.3f} rad/s is above the AX-12A's {MAX_SPEED_UNITS} units"
        )
    return units


def wire_seq(seq: int) -> int:
    """The wire sequence number (0..0xFFFE) of a core sequence number (any int >= 0)."""
    if seq < 0:
        raise InvalidInputError(f"seq = {seq}: need >= 0")
    return seq % (MAX_SEQ + 1)


def joint_tick(joint: JointSpec, angle_rad: float) -> int:
    """The servo tick for a joint angle; an angle inside the limits never rounds outside them."""
    if not math.isfinite(angle_rad):
        raise InvalidInputError(f"servo {joint.servo_id}: joint angle {angle_rad} is not finite")
    return joint.goal_tick(angle_rad)


def command_frame(cmd: BoardCommandOut, arm: ArmModel) -> ArmCommand:
    """The ARM_COMMAND frame for a core command; raises InvalidInputError on unusable values.

    Angles outside the limits are passed through (when the servo can reach the tick) so that the
    board's own check refuses them: the controller checks, the board checks again.
    """
    j = arm.joints
    q = cmd.joints_rad
    v = cmd.speeds_rad_s
    return ArmCommand(
        seq=wire_seq(cmd.seq),
        goal_ticks=(joint_tick(j[0], q[0]), joint_tick(j[1], q[1]), joint_tick(j[2], q[2])),
        speed_units=(speed_units(v[0]), speed_units(v[1]), speed_units(v[2])),
        magnet=_MAGNET_OP[cmd.magnet],
    )


def magnet_frame(cmd: MagnetCommandOut) -> MagnetCommand:
    """The MAGNET frame (applied at once) for a core magnet command."""
    return MagnetCommand(wire_seq(cmd.seq), magnet_op(cmd.action))


def magnet_op(action: MagnetAction) -> MagnetOp:
    """The wire magnet action for a core one."""
    return _MAGNET_OP[action]


def status_event(report: StatusReport, arm: ArmModel) -> BoardStatus:
    """The core's BoardStatus for a STATUS frame.

    Joints in rad through the calibration (NaN for a servo that did not answer); load as a
    fraction of the maximum torque (-1..1, + = counter-clockwise); temperatures in degrees C;
    voltage in V (NaN when no servo answered); flags as BoardFlags.
    """
    j = arm.joints
    s = report.servos

    def angle(i: int) -> float:
        t = s[i].position_ticks
        return math.nan if t == NO_POSITION else j[i].tick_to_angle(t)

    return BoardStatus(
        joints_rad=(angle(0), angle(1), angle(2)),
        moving=report.moving,
        magnet=_MAGNET_STATE[report.magnet],
        servo_errors=(s[0].error, s[1].error, s[2].error),
        last_seq=report.last_seq,
        boot_count=report.boot_count,
        flags=_BOARD_FLAGS[int(report.flags)],
        load=(
            s[0].load / LOAD_FULL_SCALE,
            s[1].load / LOAD_FULL_SCALE,
            s[2].load / LOAD_FULL_SCALE,
        ),
        temperature_c=(
            float(s[0].temperature_c),
            float(s[1].temperature_c),
            float(s[2].temperature_c),
        ),
        voltage_v=report.voltage_dv / 10.0 if report.voltage_dv else math.nan,
    )


def refusal_event(report: RefusalReport) -> BoardRefusal:
    """The core's BoardRefusal for a REFUSAL frame (reason = the wire reason code)."""
    return BoardRefusal(seq=report.seq, reason=int(report.reason))


def identity_event(report: InfoReport) -> BoardIdentity:
    """The core's BoardIdentity for an INFO frame."""
    s = report.servos
    return BoardIdentity(
        firmware=report.version,
        build_id=report.build_id,
        servo_ids=(s[0].servo_id, s[1].servo_id, s[2].servo_id),
        servo_models=(s[0].model, s[1].model, s[2].model),
        stray_id=None if report.stray_id == NO_SERVO_ID else report.stray_id,
    )


def info_unknown(report: RefusalReport) -> bool:
    """Whether a REFUSAL is a firmware older than 1.1.0 refusing INFO_REQUEST (it has no INFO)."""
    return report.reason == RefusalReason.UNKNOWN_ID and report.detail == MsgId.INFO_REQUEST


NO_IDENTITY = BoardIdentity(firmware=None)
"""A board whose firmware reports no identity."""


def report_event(report: Report, arm: ArmModel) -> BoardStatus | BoardRefusal | BoardIdentity:
    """The core event for any board-to-companion frame (an older firmware's refusal of
    INFO_REQUEST is the identity it cannot report)."""
    if isinstance(report, StatusReport):
        return status_event(report, arm)
    if isinstance(report, InfoReport):
        return identity_event(report)
    if info_unknown(report):
        return NO_IDENTITY
    return refusal_event(report)
