"""The codec's encoders: one typed output -> one pymavlink message of the dialect.

Each encoder calls the dialect's generated ``*_encode`` with keyword arguments (the message's
field names), so a field renamed or reordered in the dialect fails loudly instead of shifting
values. Text fields are cut to their ``char[N]`` size as ASCII ('?' for anything else).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from payload_ctrl.mavlink.messages import (
    ArmStatusOut,
    AutopilotVersionOut,
    CommandAckOut,
    CommandLongOut,
    ComponentMetadataOut,
    CurrentEventSequenceOut,
    DebugVectOut,
    EventOut,
    FtpReplyOut,
    HeartbeatOut,
    NamedValueFloatOut,
    NamedValueIntOut,
    ParamErrorOut,
    ParamValueOut,
    ResponseEventErrorOut,
    StatusTextOut,
)

_PARAM_ID_LEN = 16
_STATUSTEXT_LEN = 50
_NAME_LEN = 10
"""``char[N]`` sizes: PARAM param_id, STATUSTEXT text, NAMED_VALUE / DEBUG_VECT name."""


def _ascii(text: str, size: int) -> bytes:
    """``text`` as at most ``size`` ASCII bytes (others replaced by '?')."""
    return text.encode("ascii", errors="replace")[:size]


def _heartbeat(mav: Any, out: HeartbeatOut) -> Any:
    return mav.heartbeat_encode(
        type=out.mav_type,
        autopilot=out.autopilot,
        base_mode=0,
        custom_mode=0,
        system_status=out.system_status,
    )


def _command_ack(mav: Any, out: CommandAckOut) -> Any:
    return mav.command_ack_encode(
        command=out.command,
        result=out.result,
        progress=out.progress,
        result_param2=out.result_param2,
        target_system=out.target.sysid,
        target_component=out.target.compid,
    )


def _command_long(mav: Any, out: CommandLongOut) -> Any:
    p1, p2, p3, p4, p5, p6, p7 = out.params
    return mav.command_long_encode(
        target_system=out.target.sysid,
        target_component=out.target.compid,
        command=out.command,
        confirmation=out.confirmation,
        param1=p1,
        param2=p2,
        param3=p3,
        param4=p4,
        param5=p5,
        param6=p6,
        param7=p7,
    )


def _param_value(mav: Any, out: ParamValueOut) -> Any:
    return mav.param_value_encode(
        param_id=_ascii(out.name, _PARAM_ID_LEN),
        param_value=out.value,
        param_type=out.param_type,
        param_count=out.count,
        param_index=out.index,
    )


def _param_error(mav: Any, out: ParamErrorOut) -> Any:
    return mav.param_error_encode(
        target_system=out.target.sysid,
        target_component=out.target.compid,
        param_id=_ascii(out.name, _PARAM_ID_LEN),
        param_index=out.index,
        error=out.error,
    )


def _autopilot_version(mav: Any, out: AutopilotVersionOut) -> Any:
    zeros8 = (0,) * 8
    return mav.autopilot_version_encode(
        capabilities=out.capabilities,
        flight_sw_version=out.flight_sw_version,
        middleware_sw_version=0,
        os_sw_version=0,
        board_version=0,
        flight_custom_version=zeros8,
        middleware_custom_version=zeros8,
        os_custom_version=zeros8,
        vendor_id=0,
        product_id=0,
        uid=0,
    )


def _statustext(mav: Any, out: StatusTextOut) -> Any:
    return mav.statustext_encode(
        severity=out.severity,
        text=_ascii(out.text, _STATUSTEXT_LEN),
        id=out.text_id,
        chunk_seq=out.chunk_seq,
    )


def _arm_status(mav: Any, out: ArmStatusOut) -> Any:
    return mav.payload_arm_status_encode(
        time_boot_ms=out.time_boot_ms,
        arm_state=out.arm_state,
        magnet_state=out.magnet_state,
        flags=out.flags,
        joints=out.joints_rad,
        joints_goal=out.goal_joints_rad,
        end_effector=out.end_effector_m,
        phi_c=out.phi_c_rad,
        refusal_count=out.refusal_count,
        error_count=out.error_count,
        last_refusal=out.last_refusal,
        board_age_ms=out.board_age_ms,
        attitude_age_ms=out.attitude_age_ms,
        controller_sysid=out.controller_sysid,
        controller_compid=out.controller_compid,
        link_drop_count=out.link_drop_count,
        roll=out.roll_rad,
        pitch=out.pitch_rad,
    )


def _named_int(mav: Any, out: NamedValueIntOut) -> Any:
    return mav.named_value_int_encode(
        time_boot_ms=out.time_boot_ms, name=_ascii(out.name, _NAME_LEN), value=out.value
    )


def _named_float(mav: Any, out: NamedValueFloatOut) -> Any:
    return mav.named_value_float_encode(
        time_boot_ms=out.time_boot_ms, name=_ascii(out.name, _NAME_LEN), value=out.value
    )


def _debug_vect(mav: Any, out: DebugVectOut) -> Any:
    x, y, z = out.xyz
    return mav.debug_vect_encode(
        name=_ascii(out.name, _NAME_LEN), time_usec=out.time_usec, x=x, y=y, z=z
    )


_URI_LEN = 100
_FTP_PAYLOAD_LEN = 251
_EVENT_ARGS_LEN = 40
"""COMPONENT_METADATA uri char[100], FILE_TRANSFER_PROTOCOL payload and EVENT arguments."""


def _file_transfer(mav: Any, out: FtpReplyOut) -> Any:
    return mav.file_transfer_protocol_encode(
        target_network=0,
        target_system=out.target.sysid,
        target_component=out.target.compid,
        payload=list(out.payload[:_FTP_PAYLOAD_LEN].ljust(_FTP_PAYLOAD_LEN, b"\0")),
    )


def _component_metadata(mav: Any, out: ComponentMetadataOut) -> Any:
    return mav.component_metadata_encode(
        time_boot_ms=out.time_boot_ms, file_crc=out.file_crc, uri=_ascii(out.uri, _URI_LEN)
    )


def _event(mav: Any, out: EventOut) -> Any:
    return mav.event_encode(
        destination_component=0,
        destination_system=0,
        id=out.event_id,
        event_time_boot_ms=out.event_time_boot_ms,
        sequence=out.sequence,
        log_levels=out.log_levels,
        arguments=list(out.arguments[:_EVENT_ARGS_LEN].ljust(_EVENT_ARGS_LEN, b"\0")),
    )


def _current_event_sequence(mav: Any, out: CurrentEventSequenceOut) -> Any:
    return mav.current_event_sequence_encode(sequence=out.sequence, flags=out.flags)


def _response_event_error(mav: Any, out: ResponseEventErrorOut) -> Any:
    return mav.response_event_error_encode(
        target_system=out.target.sysid,
        target_component=out.target.compid,
        sequence=out.sequence,
        sequence_oldest_available=out.sequence_oldest_available,
        reason=out.reason,
    )


ENCODERS: dict[type, Callable[[Any, Any], Any]] = {
    HeartbeatOut: _heartbeat,
    CommandAckOut: _command_ack,
    CommandLongOut: _command_long,
    ParamValueOut: _param_value,
    ParamErrorOut: _param_error,
    AutopilotVersionOut: _autopilot_version,
    StatusTextOut: _statustext,
    ArmStatusOut: _arm_status,
    NamedValueIntOut: _named_int,
    NamedValueFloatOut: _named_float,
    DebugVectOut: _debug_vect,
    FtpReplyOut: _file_transfer,
    ComponentMetadataOut: _component_metadata,
    EventOut: _event,
    CurrentEventSequenceOut: _current_event_sequence,
    ResponseEventErrorOut: _response_event_error,
}
"""Output type -> its encoder, called as ``encoder(mav, out)`` with the codec's pymavlink
``MAVLink`` object (the generated ``*_encode`` methods live on it)."""
