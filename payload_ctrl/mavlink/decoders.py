"""The codec's decoder table: one decoder per message id, from field values to typed events.

Each decoder takes its message's fields by the dialect's names and in its declared order (the
senders' decoders take the sender first); :func:`_checked_decoders` holds them to it at import,
so a dialect whose fields changed stops the import instead of shifting values. Times in s,
angles in rad, positions in m.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from operator import attrgetter
from typing import Any

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.core.events import Requester, VehiclePosition
from payload_ctrl.errors import InvalidInputError
from payload_ctrl.estimation.angles import quaternion_to_euler
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.mavlink.lean import lean_table
from payload_ctrl.mavlink.messages import (
    CommandAckSeen,
    CommandEnvelope,
    EventRequestIn,
    FtpRequestIn,
    HeartbeatSeen,
    MavlinkIn,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    TargetReceived,
)
from payload_ctrl.vectors import NAN3

DecodedEvent = AttitudeSample | VehiclePosition | MavlinkIn
"""What :meth:`MavlinkCodec.decode` yields."""


def _text(raw: Any) -> str:
    """A decoded ``char[N]`` field as ``str`` (pymavlink gives str or bytes by version)."""
    if isinstance(raw, bytes):
        return raw.split(b"\x00", 1)[0].decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


def _euler_or_nan(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad) of a quaternion; NaN for a zero or non-finite one, so that the
    attitude filter drops and counts the sample (NOT_FINITE) instead of the decode failing."""
    try:
        return quaternion_to_euler(w, x, y, z)
    except InvalidInputError:
        return NAN3


def _slot_setters(cls: type, names: tuple[str, ...]) -> tuple[Callable[[Any, Any], None], ...]:
    """Setters of the slots ``names`` of the frozen, slotted dataclass ``cls``, in that order.

    Filling an instance through its slot descriptors gives the same object as ``cls(...)`` at
    half the cost of a frozen dataclass's ``__init__`` (which goes through ``object.__setattr__``
    field by field); used only for ATTITUDE, the 100 Hz stream. Every slot must be named, so a
    field added to the class stops the import instead of leaving it unset.
    """
    slots = tuple(cls.__slots__)  # type: ignore[attr-defined]
    if set(slots) != set(names):
        raise TypeError(f"{cls.__name__} has slots {slots}, expected {names}")
    return tuple(cls.__dict__[name].__set__ for name in names)


_NEW = object.__new__
(_AT_T, _AT_ROLL, _AT_PITCH, _AT_YAW, _AT_P, _AT_Q, _AT_R, _AT_DELAY, _AT_SOURCE) = _slot_setters(
    AttitudeSample,
    ("time_boot_s", "roll", "pitch", "yaw", "roll_rate", "pitch_rate", "yaw_rate", "delay_s",
     "source"),
)  # fmt: skip


# Each decoder takes its message's fields, by the dialect's names and in its declared order (the


def _attitude(
    time_boot_ms: int,
    roll: float,
    pitch: float,
    yaw: float,
    rollspeed: float,
    pitchspeed: float,
    yawspeed: float,
) -> AttitudeSample:
    sample: AttitudeSample = _NEW(AttitudeSample)
    _AT_T(sample, time_boot_ms * 1e-3)
    _AT_ROLL(sample, roll)
    _AT_PITCH(sample, pitch)
    _AT_YAW(sample, yaw)
    _AT_P(sample, rollspeed)
    _AT_Q(sample, pitchspeed)
    _AT_R(sample, yawspeed)
    _AT_DELAY(sample, 0.0)
    _AT_SOURCE(sample, "ATTITUDE")
    return sample


def _attitude_quaternion(
    time_boot_ms: int,
    q1: float,
    q2: float,
    q3: float,
    q4: float,
    rollspeed: float,
    pitchspeed: float,
    yawspeed: float,
    repr_offset_q: list[float],
) -> AttitudeSample:
    roll, pitch, yaw = _euler_or_nan(q1, q2, q3, q4)
    return AttitudeSample(
        time_boot_ms * 1e-3,
        roll,
        pitch,
        yaw,
        rollspeed,
        pitchspeed,
        yawspeed,
        source="ATTITUDE_QUATERNION",
    )


def _autopilot_state(
    target_system: int,
    target_component: int,
    time_boot_us: int,
    q: list[float],
    q_estimated_delay_us: int,
    vx: float,
    vy: float,
    vz: float,
    v_estimated_delay_us: int,
    feed_forward_angular_velocity_z: float,
    estimator_status: int,
    landed_state: int,
    angular_velocity_z: float,
) -> AttitudeSample:
    w, x, y, z = q
    roll, pitch, yaw = _euler_or_nan(w, x, y, z)
    return AttitudeSample(
        time_boot_us * 1e-6,
        roll,
        pitch,
        yaw,
        yaw_rate=angular_velocity_z,
        delay_s=q_estimated_delay_us * 1e-6,
        source="AUTOPILOT_STATE_FOR_GIMBAL_DEVICE",
    )


def _local_position(
    time_boot_ms: int, x: float, y: float, z: float, vx: float, vy: float, vz: float
) -> VehiclePosition:
    return VehiclePosition(time_boot_ms * 1e-3, (x, y, z), (vx, vy, vz))


def _heartbeat(
    source: Requester,
    type: int,
    autopilot: int,
    base_mode: int,
    custom_mode: int,
    system_status: int,
    mavlink_version: int,
) -> HeartbeatSeen:
    return HeartbeatSeen(source, type, autopilot, system_status)


def _command_long(
    source: Requester,
    target_system: int,
    target_component: int,
    command: int,
    confirmation: int,
    param1: float,
    param2: float,
    param3: float,
    param4: float,
    param5: float,
    param6: float,
    param7: float,
) -> CommandEnvelope:
    return CommandEnvelope(
        source,
        target_system,
        target_component,
        command,
        (param1, param2, param3, param4, param5, param6, param7),
        confirmation,
    )


def _command_int(
    source: Requester,
    target_system: int,
    target_component: int,
    frame: int,
    command: int,
    current: int,
    autocontinue: int,
    param1: float,
    param2: float,
    param3: float,
    param4: float,
    x: int,
    y: int,
    z: float,
) -> CommandEnvelope:
    return CommandEnvelope(
        source,
        target_system,
        target_component,
        command,
        (param1, param2, param3, param4, float(x), float(y), z),
        0,
        frame,
    )


def _command_ack(
    source: Requester,
    command: int,
    result: int,
    progress: int,
    result_param2: int,
    target_system: int,
    target_component: int,
) -> CommandAckSeen:
    return CommandAckSeen(source, target_system, target_component, command, result)


def _param_request_list(
    source: Requester, target_system: int, target_component: int
) -> ParamRequestList:
    return ParamRequestList(source, target_system, target_component)


def _param_request_read(
    source: Requester, target_system: int, target_component: int, param_id: Any, param_index: int
) -> ParamRequestRead:
    return ParamRequestRead(source, target_system, target_component, _text(param_id), param_index)


def _param_set(
    source: Requester,
    target_system: int,
    target_component: int,
    param_id: Any,
    param_value: float,
    param_type: int,
) -> ParamSet:
    return ParamSet(
        source, target_system, target_component, _text(param_id), param_value, param_type
    )


def _arm_target(
    source: Requester,
    time_boot_ms: int,
    target_system: int,
    target_component: int,
    frame: int,
    x: float,
    y: float,
    z: float,
    vx: float,
    vy: float,
    vz: float,
) -> TargetReceived:
    return TargetReceived(
        source,
        target_system,
        target_component,
        frame,
        (x, y, z),
        (vx, vy, vz),
        time_boot_ms * 1e-3,
    )


def _file_transfer(
    source: Requester,
    target_network: int,
    target_system: int,
    target_component: int,
    payload: Any,
) -> FtpRequestIn:
    return FtpRequestIn(source, target_system, target_component, bytes(payload))


def _request_event(
    source: Requester,
    target_system: int,
    target_component: int,
    first_sequence: int,
    last_sequence: int,
) -> EventRequestIn:
    return EventRequestIn(source, target_system, target_component, first_sequence, last_sequence)


def _checked_decoders(
    decoders: dict[int, Callable[..., DecodedEvent]], *leading: str
) -> dict[int, Callable[..., DecodedEvent]]:
    """``decoders``, each checked to take ``leading`` and then its message's fields by name in
    declared order: a dialect whose fields changed stops the import instead of shifting values."""
    for msg_id, decoder in decoders.items():
        expected = [*leading, *dialect.mavlink_map[msg_id].fieldnames]
        names = list(inspect.signature(decoder).parameters)
        if names != expected:
            raise TypeError(f"{decoder.__name__} takes {names}, message {msg_id} has {expected}")
    return decoders


def _field_values(msg_id: int) -> Callable[[Any], tuple[Any, ...]]:
    """The field values of a pymavlink message of ``msg_id``, in declared order."""
    names = dialect.mavlink_map[msg_id].fieldnames
    get = attrgetter(*names)
    return get if len(names) > 1 else lambda msg: (get(msg),)


VEHICLE_DECODERS = _checked_decoders(
    {
        dialect.MAVLINK_MSG_ID_ATTITUDE: _attitude,
        dialect.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: _attitude_quaternion,
        dialect.MAVLINK_MSG_ID_AUTOPILOT_STATE_FOR_GIMBAL_DEVICE: _autopilot_state,
        dialect.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _local_position,
    }
)
"""Vehicle data: the core's events, which carry no sender."""
DECODERS = _checked_decoders(
    {
        dialect.MAVLINK_MSG_ID_HEARTBEAT: _heartbeat,
        dialect.MAVLINK_MSG_ID_COMMAND_LONG: _command_long,
        dialect.MAVLINK_MSG_ID_COMMAND_INT: _command_int,
        dialect.MAVLINK_MSG_ID_COMMAND_ACK: _command_ack,
        dialect.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: _param_request_list,
        dialect.MAVLINK_MSG_ID_PARAM_REQUEST_READ: _param_request_read,
        dialect.MAVLINK_MSG_ID_PARAM_SET: _param_set,
        dialect.MAVLINK_MSG_ID_PAYLOAD_ARM_TARGET: _arm_target,
        dialect.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: _file_transfer,
        dialect.MAVLINK_MSG_ID_REQUEST_EVENT: _request_event,
    },
    "source",
)
"""Messages from a sender: events that carry it (a :class:`Requester`)."""
FIELDS = {msg_id: _field_values(msg_id) for msg_id in (*VEHICLE_DECODERS, *DECODERS)}
"""Field values off a pymavlink message, for the decoders (the pymavlink path)."""
LEAN = lean_table([*VEHICLE_DECODERS, *DECODERS])
"""The messages a datagram may hold to be read without pymavlink (see ``MavlinkCodec.decode``):
those we decode that have no char field."""
