"""MAVLink-only events: what the adapter decodes that is not a core event, and what it encodes.

Inbound events carry ``source``, the sender's system and component id. Outbound messages are
plain values; the adapter adds the header (our ids, sequence, signature) when it encodes them.
Angles are radians, lengths metres, times seconds unless a name says otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from payload_ctrl.core.events import Requester
from payload_ctrl.vectors import Vec3

# ---------------------------------------------------------------- inbound


@dataclass(frozen=True, slots=True)
class HeartbeatSeen:
    """A HEARTBEAT from ``source``: MAV_TYPE, MAV_AUTOPILOT and MAV_STATE numbers."""

    source: Requester
    mav_type: int
    autopilot: int
    system_status: int


@dataclass(frozen=True, slots=True)
class CommandEnvelope:
    """A COMMAND_LONG or COMMAND_INT, not interpreted yet.

    ``params`` are param1..param7. For COMMAND_INT, params 5 and 6 are the raw int32 ``x`` and
    ``y`` (as floats, unscaled) and ``frame`` is its frame field; COMMAND_LONG has ``frame`` None.
    """

    source: Requester
    target_system: int
    target_component: int
    command: int
    params: tuple[float, float, float, float, float, float, float]
    confirmation: int = 0
    frame: int | None = None


@dataclass(frozen=True, slots=True)
class CommandAckSeen:
    """A COMMAND_ACK from ``source`` for ``command`` (MAV_RESULT ``result``)."""

    source: Requester
    target_system: int
    target_component: int
    command: int
    result: int


@dataclass(frozen=True, slots=True)
class TargetReceived:
    """A PAYLOAD_ARM_TARGET, not validated yet (``frame`` is the raw PAYLOAD_FRAME number)."""

    source: Requester
    target_system: int
    target_component: int
    frame: int
    position_m: Vec3
    velocity_m_s: Vec3
    time_boot_s: float


@dataclass(frozen=True, slots=True)
class ParamRequestList:
    """PARAM_REQUEST_LIST: send every parameter."""

    source: Requester
    target_system: int
    target_component: int


@dataclass(frozen=True, slots=True)
class ParamRequestRead:
    """PARAM_REQUEST_READ: one parameter, by ``name`` when ``index`` is -1, else by ``index``."""

    source: Requester
    target_system: int
    target_component: int
    name: str
    index: int


@dataclass(frozen=True, slots=True)
class ParamSet:
    """PARAM_SET: set ``name`` to ``value`` (``param_type`` is the sender's MAV_PARAM_TYPE)."""

    source: Requester
    target_system: int
    target_component: int
    name: str
    value: float
    param_type: int


@dataclass(frozen=True, slots=True)
class FtpRequestIn:
    """A FILE_TRANSFER_PROTOCOL request: its 251-byte ``payload`` (mavlink.io "FTP")."""

    source: Requester
    target_system: int
    target_component: int
    payload: bytes


@dataclass(frozen=True, slots=True)
class EventRequestIn:
    """REQUEST_EVENT: send again the events ``first_sequence`` .. ``last_sequence`` (may wrap)."""

    source: Requester
    target_system: int
    target_component: int
    first_sequence: int
    last_sequence: int


@dataclass(frozen=True, slots=True)
class LinkDrop:
    """Bytes or a packet the adapter could not accept (bad CRC, unknown id, refused signature...).

    ``reason`` is a short fixed word (``"garbage"``, ``"crc"``, ``"unknown_id"``, ``"signature"``,
    ``"replay"``, ``"unsigned"``); ``count`` how many packets (or garbage runs) it stands for.
    """

    reason: str
    count: int = 1


# ---------------------------------------------------------------- outbound


@dataclass(frozen=True, slots=True)
class HeartbeatOut:
    """Our HEARTBEAT: MAV_TYPE, MAV_AUTOPILOT, MAV_STATE."""

    mav_type: int
    autopilot: int
    system_status: int


@dataclass(frozen=True, slots=True)
class CommandAckOut:
    """COMMAND_ACK to ``target``: MAV_RESULT ``result``, ``progress`` (0-100, 255 unknown)."""

    target: Requester
    command: int
    result: int
    progress: int = 0
    result_param2: int = 0


@dataclass(frozen=True, slots=True)
class CommandLongOut:
    """COMMAND_LONG to ``target`` (a request of ours, e.g. MAV_CMD_SET_MESSAGE_INTERVAL)."""

    target: Requester
    command: int
    params: tuple[float, float, float, float, float, float, float]
    confirmation: int = 0


@dataclass(frozen=True, slots=True)
class ParamValueOut:
    """PARAM_VALUE: ``name`` = ``value`` (MAV_PARAM_TYPE ``param_type``), ``index`` of ``count``."""

    name: str
    value: float
    param_type: int
    count: int
    index: int


@dataclass(frozen=True, slots=True)
class StatusTextOut:
    """STATUSTEXT: MAV_SEVERITY ``severity`` (0 emergency .. 7 debug), at most 50 characters.

    A longer text goes as chunks sharing a nonzero ``text_id``, ``chunk_seq`` 0, 1, ...; the last
    chunk is shorter than 50 characters (empty when the text fills its chunks exactly).
    """

    severity: int
    text: str
    text_id: int = 0
    chunk_seq: int = 0


@dataclass(frozen=True, slots=True)
class ParamErrorOut:
    """PARAM_ERROR to ``target``: ``name`` (or ``index``) and its MAV_PARAM_ERROR ``error``."""

    target: Requester
    name: str
    index: int
    error: int


@dataclass(frozen=True, slots=True)
class AutopilotVersionOut:
    """AUTOPILOT_VERSION: MAV_PROTOCOL_CAPABILITY bits and the software version (flight_sw)."""

    capabilities: int
    flight_sw_version: int


@dataclass(frozen=True, slots=True)
class ArmStatusOut:
    """PAYLOAD_ARM_STATUS, field for field (see the dialect XML)."""

    time_boot_ms: int
    arm_state: int
    magnet_state: int
    flags: int
    joints_rad: Vec3
    goal_joints_rad: Vec3
    end_effector_m: Vec3
    phi_c_rad: float
    refusal_count: int
    error_count: int
    last_refusal: int
    board_age_ms: int
    attitude_age_ms: int
    controller_sysid: int
    controller_compid: int
    link_drop_count: int
    roll_rad: float = math.nan
    """The attitude the level frame is turned with (rad; NaN: none); a MAVLink 2 extension."""
    pitch_rad: float = math.nan


@dataclass(frozen=True, slots=True)
class NamedValueIntOut:
    """NAMED_VALUE_INT ``name`` (at most 10 characters) = ``value`` (int32)."""

    time_boot_ms: int
    name: str
    value: int


@dataclass(frozen=True, slots=True)
class NamedValueFloatOut:
    """NAMED_VALUE_FLOAT ``name`` (at most 10 characters) = ``value``."""

    time_boot_ms: int
    name: str
    value: float


@dataclass(frozen=True, slots=True)
class DebugVectOut:
    """DEBUG_VECT ``name`` (at most 10 characters) = (x, y, z); ``time_usec`` since start."""

    time_usec: int
    name: str
    xyz: Vec3


@dataclass(frozen=True, slots=True)
class FtpReplyOut:
    """FILE_TRANSFER_PROTOCOL to ``target``: a reply ``payload`` of the FTP server."""

    target: Requester
    payload: bytes


@dataclass(frozen=True, slots=True)
class ComponentMetadataOut:
    """COMPONENT_METADATA: the general metadata file's MAVLink FTP ``uri`` and its CRC32."""

    time_boot_ms: int
    file_crc: int
    uri: str


@dataclass(frozen=True, slots=True)
class EventOut:
    """EVENT (broadcast): event ``event_id`` of the events metadata, ``sequence`` number,
    ``log_levels`` (internal << 4 | external), up to 40 bytes of ``arguments``."""

    event_id: int
    event_time_boot_ms: int
    sequence: int
    log_levels: int
    arguments: bytes


@dataclass(frozen=True, slots=True)
class CurrentEventSequenceOut:
    """CURRENT_EVENT_SEQUENCE: the latest event's ``sequence``; ``flags`` 1: reset (new start)."""

    sequence: int
    flags: int


@dataclass(frozen=True, slots=True)
class ResponseEventErrorOut:
    """RESPONSE_EVENT_ERROR to ``target``: event ``sequence`` is gone; the oldest still kept."""

    target: Requester
    sequence: int
    sequence_oldest_available: int
    reason: int = 0  # MAV_EVENT_ERROR_REASON_UNAVAILABLE


MavlinkIn = (
    HeartbeatSeen
    | CommandEnvelope
    | CommandAckSeen
    | TargetReceived
    | ParamRequestList
    | ParamRequestRead
    | ParamSet
    | FtpRequestIn
    | EventRequestIn
    | LinkDrop
)
"""Everything the adapter decodes besides core events."""

MavlinkOut = (
    HeartbeatOut
    | CommandAckOut
    | CommandLongOut
    | ParamValueOut
    | ParamErrorOut
    | AutopilotVersionOut
    | StatusTextOut
    | ArmStatusOut
    | NamedValueIntOut
    | NamedValueFloatOut
    | DebugVectOut
    | FtpReplyOut
    | ComponentMetadataOut
    | EventOut
    | CurrentEventSequenceOut
    | ResponseEventErrorOut
)
"""Everything the adapter encodes."""


@dataclass(frozen=True, slots=True)
class SysidChanged:
    """For the loop: our system id is now ``sysid`` (latched to the autopilot's)."""

    sysid: int
