"""MAVLink numbers the component uses, and the dialect's ids.

The dialect's ids are stated (and their range justified) in ``mavlink_defs/payload_ctrl.xml``;
numbers pymavlink 2.4.50's XML lacks (MAV_RESULT 10) are written here as the current spec fixes.
"""

from __future__ import annotations

from enum import IntEnum

from payload_ctrl.core.events import TargetFrame

MAV_TYPE_GRIPPER = 48
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_COMP_ID_ALL = 0

MAV_CMD_DO_GRIPPER = 211
GRIPPER_ACTION_RELEASE = 0
GRIPPER_ACTION_GRAB = 1
GRIPPER_ACTION_HOLD = 2
"""MAV_CMD_DO_GRIPPER param 2 (common.xml GRIPPER_ACTIONS)."""
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_PAYLOAD_MOVE = 47100
MAV_CMD_PAYLOAD_HOLD = 47101
MAV_CMD_PAYLOAD_PARK = 47102
MAV_CMD_PAYLOAD_STOP = 47103
MAV_CMD_PAYLOAD_CONTROL = 47104

MSG_ID_HEARTBEAT = 0
MSG_ID_AUTOPILOT_VERSION = 148
MSG_ID_DEBUG_VECT = 250
MSG_ID_NAMED_VALUE_FLOAT = 251
MSG_ID_NAMED_VALUE_INT = 252
MSG_ID_PAYLOAD_ARM_TARGET = 54100
MSG_ID_PAYLOAD_ARM_STATUS = 54101

MAV_PROTOCOL_CAPABILITY_COMMAND_INT = 8
MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE = 16
MAV_PROTOCOL_CAPABILITY_MAVLINK2 = 8192
MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST = 131072

MAV_PARAM_TYPE_UINT8 = 1
MAV_PARAM_TYPE_INT8 = 2
MAV_PARAM_TYPE_UINT16 = 3
MAV_PARAM_TYPE_INT16 = 4
MAV_PARAM_TYPE_UINT32 = 5
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


class ParamError(IntEnum):
    """MAV_PARAM_ERROR values we send in PARAM_ERROR."""

    DOES_NOT_EXIST = 1
    VALUE_OUT_OF_RANGE = 2
    PERMISSION_DENIED = 3


DEFAULT_COMPID = 50
"""MAV_COMP_ID_USER26. MAVLink keeps 25-99 for private components; no common.xml id fits an arm
(169 is MAV_COMP_ID_WINCH, 158 PERIPHERAL is for devices without parameters), 1-6 address
autopilot-wired grippers in MAV_CMD_DO_GRIPPER, and 190-198 / 240 are taken by ground stations,
MAVSDK (195) and mavros. The low end of the private range is reallocated last."""


class MavResult(IntEnum):
    """MAV_RESULT values we send (10 is in the current spec, not in pymavlink 2.4.50's XML)."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    NOT_IN_CONTROL = 10


FRAME_BY_NUMBER = {
    1: TargetFrame.LOCAL_NED,  # MAV_FRAME_LOCAL_NED
    12: TargetFrame.BODY_FRD,  # MAV_FRAME_BODY_FRD
    20: TargetFrame.LEVEL,  # MAV_FRAME_LOCAL_FRD
}
"""PAYLOAD_FRAME numbers (the MAV_FRAME numbers of the same frames) to core frames."""

COMMAND_NAMES = {
    MAV_CMD_DO_GRIPPER: "GRIPPER",
    MAV_CMD_REQUEST_MESSAGE: "REQUEST_MESSAGE",
    MAV_CMD_SET_MESSAGE_INTERVAL: "SET_MESSAGE_INTERVAL",
    MAV_CMD_PAYLOAD_MOVE: "MOVE",
    MAV_CMD_PAYLOAD_HOLD: "HOLD",
    MAV_CMD_PAYLOAD_PARK: "PARK",
    MAV_CMD_PAYLOAD_STOP: "STOP",
    MAV_CMD_PAYLOAD_CONTROL: "CONTROL",
}
"""The commands the component answers, with the short name its STATUSTEXTs use."""

MIRROR_IDS = frozenset({MSG_ID_DEBUG_VECT, MSG_ID_NAMED_VALUE_FLOAT, MSG_ID_NAMED_VALUE_INT})
"""The standard messages the status mirror uses (requested or paced together)."""
