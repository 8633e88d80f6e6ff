"""The one module that owns pymavlink: bytes in -> typed events, typed outputs -> bytes.

The dialect is imported explicitly (``mavlink_defs.generated.payload_ctrl``, wire protocol 2.0);
nothing here reads pymavlink's dialect environment variables, and no ``MAVLink_*_message`` leaves
this module. :class:`MavlinkCodec` is sans-I/O (it parses with ``MAVLink.parse_buffer``, or plain
datagrams with the lean reader of :mod:`payload_ctrl.mavlink.lean` built on the dialect's own
tables, and packs with the generated encoders, through the lean writer on an unsigned link);
:class:`MavlinkTransport` is the thin I/O edge that moves raw bytes only (over
``mavutil.mavlink_connection``, or our own bounded UDP server for ``udpin``).
"""

from __future__ import annotations

import hashlib
import inspect
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from operator import attrgetter
from typing import Any

from pymavlink import mavutil

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.core.events import Requester, VehiclePosition
from payload_ctrl.errors import ConfigError, InvalidInputError, PortOpenError
from payload_ctrl.estimation.angles import quaternion_to_euler
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.mavlink.lean import ParsedPacket, lean_table, pack_unsigned, read_datagram
from payload_ctrl.mavlink.messages import (
    ArmStatusOut,
    AutopilotVersionOut,
    CommandAckOut,
    CommandAckSeen,
    CommandEnvelope,
    CommandLongOut,
    DebugVectOut,
    HeartbeatOut,
    HeartbeatSeen,
    LinkDrop,
    MavlinkIn,
    MavlinkOut,
    NamedValueFloatOut,
    NamedValueIntOut,
    ParamErrorOut,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValueOut,
    StatusTextOut,
    TargetReceived,
)
from payload_ctrl.mavlink.signing import ReplayGuard, SigningConfig
from payload_ctrl.mavlink.udp_server import PeerTable, UdpServer

DecodedEvent = AttitudeSample | VehiclePosition | MavlinkIn
"""What :meth:`MavlinkCodec.decode` yields."""

_SIGNATURE_LEN = 6
_NEW_STREAM_MAX_LAG = 6_000_000
"""A new signed stream may start at most 60 s (in 10 us units) behind our timestamp."""
_RADIO_STATUS = 109
"""RADIO_STATUS comes from radios that cannot sign: accepted unsigned (MAVLink signing guide)."""


@dataclass(slots=True)
class LinkCounters:
    """What the codec has seen since it was created (packets, and packets it could not take)."""

    packets: int = 0
    """Packets decoded and accepted."""
    ignored: int = 0
    """Valid packets of messages the component has no use for."""
    foreign_vehicle_data: int = 0
    """Attitude or position from anyone but our system's autopilot (not passed on)."""
    garbage: int = 0
    """Runs of bytes that were not a packet (bad start byte, truncated datagram)."""
    bad_packet: int = 0
    """Packets with a bad CRC, length or header."""
    unknown_id: int = 0
    """Packets whose message id the dialect does not know (CRC_EXTRA unknown: not checkable)."""
    bad_signature: int = 0
    """Signed packets whose signature does not match our key."""
    replayed: int = 0
    """Correctly signed packets whose timestamp did not advance (replays)."""
    unsigned_refused: int = 0
    """Unsigned packets refused because signing is required."""
    by_reason: dict[str, int] = field(default_factory=dict)
    """Drop counts by :class:`LinkDrop` reason word."""

    @property
    def dropped(self) -> int:
        """Packets or byte runs that were dropped, for any reason."""
        return (
            self.garbage
            + self.bad_packet
            + self.unknown_id
            + self.bad_signature
            + self.replayed
            + self.unsigned_refused
        )


class _CheckedMAVLink(dialect.MAVLink):  # type: ignore[misc]
    """pymavlink's parser with a signature check that tells a forgery from a replay.

    pymavlink's own check records a stream's timestamp before it verifies the signature, so one
    forged packet with a far-future timestamp would lock the real sender out; here the signature is
    checked first and only a verified packet moves the stream's timestamp. The streams' timestamps
    are kept by a :class:`ReplayGuard`, which keeps them across restarts.
    """

    def __init__(self, src_system: int, src_component: int) -> None:
        super().__init__(None, srcSystem=src_system, srcComponent=src_component)
        self.robust_parsing = True
        self.signature_faults: list[str] = []
        """Why each refused packet not yet reported was refused, in order: "signature",
        "replay" or "unsigned" (one per "Invalid signature" bad-data message)."""
        self._fault = ""
        self.signing_required = False
        self._check_failed = False
        self.replay_guard = ReplayGuard()

    def check_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        self._check_failed = True
        self._fault = "signature"
        key = self.signing.secret_key
        digest = hashlib.sha256(key + bytes(msgbuf[:-_SIGNATURE_LEN])).digest()
        if digest[:_SIGNATURE_LEN] != bytes(msgbuf[-_SIGNATURE_LEN:]):
            return False
        low, high = struct.unpack_from("<IH", msgbuf, len(msgbuf) - 12)
        timestamp = low | (high << 32)
        stream = (msgbuf[-13], src_system, src_component)
        guard = self.replay_guard
        if not guard.admits(stream, timestamp) or (
            guard.is_new(stream) and timestamp + _NEW_STREAM_MAX_LAG < self.signing.timestamp
        ):
            self._fault = "replay"
            return False
        guard.accept(stream, timestamp)
        self.signing.timestamp = max(self.signing.timestamp, timestamp)
        self._check_failed = False
        return True

    def allow_unsigned(self, _mav: Any, msg_id: int) -> bool:
        """pymavlink's ``allow_unsigned_callback``: never a failed signature, else per policy."""
        if self._check_failed:  # asked about a packet whose signature just failed
            self._check_failed = False
            self.signature_faults.append(self._fault)
            return False
        if self.signing_required and msg_id != _RADIO_STATUS:
            self.signature_faults.append("unsigned")
            return False
        return True


def _text(raw: Any) -> str:
    """A decoded ``char[N]`` field as ``str`` (pymavlink gives str or bytes by version)."""
    if isinstance(raw, bytes):
        return raw.split(b"\x00", 1)[0].decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


def _ascii(text: str, size: int) -> bytes:
    """``text`` as at most ``size`` ASCII bytes (others replaced by '?')."""
    return text.encode("ascii", errors="replace")[:size]


class MavlinkCodec:
    """Sans-I/O MAVLink codec of the payload-ctrl dialect: no sockets, no clock.

    Parameters
    ----------
    sysid, compid
        Our system and component id (the header of everything we encode).
    signing
        Signing configuration, or None for an unsigned link.
    vehicle_compid
        Attitude and position are taken only from this component of our own system (the
        autopilot, MAV_COMP_ID_AUTOPILOT1 = 1); from anyone else they are counted and dropped.

    Notes
    -----
    ``decode`` keeps partial packets between calls (a byte stream: serial, TCP); pass
    ``packet_boundary=True`` for a datagram, after which a partial packet cannot be completed and
    is counted as garbage instead of eating the start of the next datagram.
    """

    def __init__(
        self,
        sysid: int,
        compid: int,
        signing: SigningConfig | None = None,
        *,
        vehicle_compid: int = 1,
    ) -> None:
        for name, value in (("sysid", sysid), ("compid", compid)):
            if not 1 <= value <= 255:
                raise ConfigError(f"{name} must be 1-255, got {value}")
        self._mav = _CheckedMAVLink(sysid, compid)
        self.counters = LinkCounters()
        self.vehicle_compid = vehicle_compid
        self._sources: dict[tuple[int, int], Requester] = {}
        self.signing_required = False
        if signing is not None:
            self._mav.signing.secret_key = signing.key
            self._mav.signing.link_id = signing.link_id
            self._mav.signing.timestamp = signing.initial_timestamp
            self._mav.signing.sign_outgoing = True
            self._mav.signing.allow_unsigned_callback = self._mav.allow_unsigned
            self._mav.signing_required = signing.required
            self._mav.replay_guard = ReplayGuard(
                signing.stream_floors, signing.others_floor, signing.save_streams
            )
            self.signing_required = signing.required
        self._vehicle_decoders = _VEHICLE_DECODERS
        self._decoders = _DECODERS
        self._encoders: dict[type, Callable[[Any], Any]] = {
            HeartbeatOut: self._encode_heartbeat,
            CommandAckOut: self._encode_command_ack,
            CommandLongOut: self._encode_command_long,
            ParamValueOut: self._encode_param_value,
            ParamErrorOut: self._encode_param_error,
            AutopilotVersionOut: self._encode_autopilot_version,
            StatusTextOut: self._encode_statustext,
            ArmStatusOut: self._encode_arm_status,
            NamedValueIntOut: self._encode_named_int,
            NamedValueFloatOut: self._encode_named_float,
            DebugVectOut: self._encode_debug_vect,
        }
        self._lean = _LEAN

    # ------------------------------------------------------------ identity and signing

    @property
    def sysid(self) -> int:
        """Our system id (changes when the component latches the autopilot's)."""
        return int(self._mav.srcSystem)

    @sysid.setter
    def sysid(self, value: int) -> None:
        if not 1 <= value <= 255:
            raise InvalidInputError(f"sysid must be 1-255, got {value}")
        self._mav.srcSystem = value

    @property
    def compid(self) -> int:
        """Our component id."""
        return int(self._mav.srcComponent)

    @property
    def signing_timestamp(self) -> int:
        """The signing timestamp we would send next (persist it; 0 when not signing)."""
        return int(self._mav.signing.timestamp)

    @property
    def replay_guard(self) -> ReplayGuard:
        """The incoming streams' timestamps (its ``save_errors``: reservations not written)."""
        guard: ReplayGuard = self._mav.replay_guard
        return guard

    # ------------------------------------------------------------ bytes -> events

    def decode(self, data: bytes, *, packet_boundary: bool = False) -> list[DecodedEvent]:
        """Parse ``data`` and return the events it completes, in order.

        Packets the component has no use for are counted in ``counters.ignored``; every packet or
        byte run that could not be accepted yields a :class:`LinkDrop` (and is counted).

        A datagram (``packet_boundary=True``) on an unsigned link, with no partial packet
        buffered, whose packets are all plain MAVLink 2 packets of the messages in the lean table
        (:mod:`payload_ctrl.mavlink.lean`) with a correct CRC, is read without pymavlink's parser;
        anything else goes through pymavlink (:meth:`_decode_reference`). Events and counters are
        the same either way. The one difference: the lean path leaves pymavlink's own link
        statistics (``total_packets_received``, ``total_bytes_received``...) as they were, and
        nothing in payload-ctrl reads them.
        """
        mav = self._mav
        if (
            packet_boundary
            and self._lean
            and len(mav.buf) == mav.buf_index  # no partial packet waits in pymavlink's parser
            and mav.signing.secret_key is None
        ):
            packets = read_datagram(data, self._lean)
            if packets is not None:
                # pymavlink's parser statistics (total_packets_received, total_bytes_received,
                # signing.sig_count...) do not see these packets: nothing in payload-ctrl reads
                # them (and neither path tracks sequence numbers).
                return self._deliver(packets)
        return self._decode_reference(data, packet_boundary=packet_boundary)

    def _decode_reference(
        self, data: bytes, *, packet_boundary: bool = False
    ) -> list[DecodedEvent]:
        """:meth:`decode` through pymavlink's parser (for any input)."""
        mav = self._mav
        messages = mav.parse_buffer(data) if data else None
        packets: list[ParsedPacket] = []
        for msg in messages or ():
            header = msg._header
            msg_id = header.msgId
            values = _FIELDS.get(msg_id)
            fields = msg if values is None else values(msg)
            packets.append((msg_id, header.srcSystem, header.srcComponent, fields))
        events = self._deliver(packets)
        if packet_boundary and len(mav.buf) > mav.buf_index:
            mav.buf = bytearray()
            mav.buf_index = 0
            mav.expected_length = dialect.HEADER_LEN_V1 + 2
            events.append(self._count("garbage"))
        return events

    def _deliver(self, packets: list[ParsedPacket]) -> list[DecodedEvent]:
        """The events of parsed packets, and their counts: one logic for both parsers.

        Each packet is (message id, sender's sysid, sender's compid, fields): for the messages we
        decode their field values in declared order (as the lean reader gives them, and as
        :data:`_FIELDS` takes them off a pymavlink message); else the pymavlink message (a
        negative id: pymavlink's bad data, a drop).
        """
        events: list[DecodedEvent] = []
        counters = self.counters
        counters.packets += len(packets)  # drops are taken off again below
        vehicle_decoders = self._vehicle_decoders
        vehicle_compid = self.vehicle_compid
        our_sysid = self._mav.srcSystem
        decoders = self._decoders
        sources = self._sources
        for msg_id, src_system, src_component, fields in packets:
            vehicle_decoder = vehicle_decoders.get(msg_id)
            if vehicle_decoder is not None:
                if src_component == vehicle_compid and src_system == our_sysid:
                    events.append(vehicle_decoder(*fields))
                else:
                    counters.foreign_vehicle_data += 1
                continue
            decoder = decoders.get(msg_id)
            if decoder is not None:
                key = (src_system, src_component)
                source = sources.get(key)
                if source is None:
                    source = self._source(key)
                events.append(decoder(source, *fields))
            elif msg_id >= 0:
                counters.ignored += 1
            else:
                counters.packets -= 1
                events.append(self._drop(fields))
        return events

    def _source(self, key: tuple[int, int]) -> Requester:
        """The (cached) Requester of a sender; the cache is bounded by the 65025 possible ids."""
        source = Requester(*key)
        self._sources[key] = source
        return source

    def _drop(self, msg: Any) -> LinkDrop:
        if msg._header.msgId == dialect.MAVLINK_MSG_ID_UNKNOWN:
            return self._count("unknown_id")
        reason = str(getattr(msg, "reason", ""))
        if reason == "Bad prefix":
            return self._count("garbage")
        if reason == "Invalid signature":
            faults = self._mav.signature_faults
            fault = faults.pop(0) if faults else "signature"
            return self._count(
                {"replay": "replayed", "unsigned": "unsigned_refused"}.get(fault, "bad_signature")
            )
        return self._count("bad_packet")

    def _count(self, reason: str) -> LinkDrop:
        counters = self.counters
        setattr(counters, reason, getattr(counters, reason) + 1)
        counters.by_reason[reason] = counters.by_reason.get(reason, 0) + 1
        return LinkDrop(reason)

    # ------------------------------------------------------------ outputs -> bytes

    def encode(self, out: MavlinkOut) -> bytes:
        """Pack one output as a MAVLink 2 packet (signed when signing is configured)."""
        encoder = self._encoders.get(type(out))
        if encoder is None:
            raise InvalidInputError(f"no MAVLink encoding for {type(out).__name__}")
        msg = encoder(out)
        mav = self._mav
        # unsigned: the lean writer, byte for byte pymavlink's pack (tests/mavlink/test_lean_pack)
        lean = (
            None
            if mav.signing.sign_outgoing
            else pack_unsigned(msg, mav.seq, mav.srcSystem, mav.srcComponent)
        )
        packet = lean if lean is not None else bytes(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
        return packet

    def _encode_heartbeat(self, out: HeartbeatOut) -> Any:
        return self._mav.heartbeat_encode(out.mav_type, out.autopilot, 0, 0, out.system_status)

    def _encode_command_ack(self, out: CommandAckOut) -> Any:
        return self._mav.command_ack_encode(
            out.command,
            out.result,
            out.progress,
            out.result_param2,
            out.target.sysid,
            out.target.compid,
        )

    def _encode_command_long(self, out: CommandLongOut) -> Any:
        return self._mav.command_long_encode(
            out.target.sysid, out.target.compid, out.command, out.confirmation, *out.params
        )

    def _encode_param_value(self, out: ParamValueOut) -> Any:
        return self._mav.param_value_encode(
            _ascii(out.name, 16), out.value, out.param_type, out.count, out.index
        )

    def _encode_param_error(self, out: ParamErrorOut) -> Any:
        return self._mav.param_error_encode(
            out.target.sysid, out.target.compid, _ascii(out.name, 16), out.index, out.error
        )

    def _encode_autopilot_version(self, out: AutopilotVersionOut) -> Any:
        zeros8 = (0,) * 8
        return self._mav.autopilot_version_encode(
            out.capabilities, out.flight_sw_version, 0, 0, 0, zeros8, zeros8, zeros8, 0, 0, 0
        )

    def _encode_statustext(self, out: StatusTextOut) -> Any:
        return self._mav.statustext_encode(
            out.severity, _ascii(out.text, 50), out.text_id, out.chunk_seq
        )

    def _encode_arm_status(self, out: ArmStatusOut) -> Any:
        return self._mav.payload_arm_status_encode(
            out.time_boot_ms,
            out.arm_state,
            out.magnet_state,
            out.flags,
            out.joints_rad,
            out.goal_joints_rad,
            out.end_effector_m,
            out.phi_c_rad,
            out.refusal_count,
            out.error_count,
            out.last_refusal,
            out.board_age_ms,
            out.attitude_age_ms,
            out.controller_sysid,
            out.controller_compid,
            out.link_drop_count,
            out.roll_rad,
            out.pitch_rad,
        )

    def _encode_named_int(self, out: NamedValueIntOut) -> Any:
        return self._mav.named_value_int_encode(out.time_boot_ms, _ascii(out.name, 10), out.value)

    def _encode_named_float(self, out: NamedValueFloatOut) -> Any:
        return self._mav.named_value_float_encode(out.time_boot_ms, _ascii(out.name, 10), out.value)

    def _encode_debug_vect(self, out: DebugVectOut) -> Any:
        x, y, z = out.xyz
        return self._mav.debug_vect_encode(_ascii(out.name, 10), out.time_usec, x, y, z)


# ---------------------------------------------------------------- one decoder per message id


def _euler_or_nan(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad) of a quaternion; NaN for a zero or non-finite one, so that the
    attitude filter drops and counts the sample (NOT_FINITE) instead of the decode failing."""
    try:
        return quaternion_to_euler(w, x, y, z)
    except InvalidInputError:
        return (math.nan, math.nan, math.nan)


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
# senders' decoders take the sender first); _checked_decoders holds them to it at import.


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


_VEHICLE_DECODERS = _checked_decoders(
    {
        dialect.MAVLINK_MSG_ID_ATTITUDE: _attitude,
        dialect.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: _attitude_quaternion,
        dialect.MAVLINK_MSG_ID_AUTOPILOT_STATE_FOR_GIMBAL_DEVICE: _autopilot_state,
        dialect.MAVLINK_MSG_ID_LOCAL_POSITION_NED: _local_position,
    }
)
"""Vehicle data: the core's events, which carry no sender."""
_DECODERS = _checked_decoders(
    {
        dialect.MAVLINK_MSG_ID_HEARTBEAT: _heartbeat,
        dialect.MAVLINK_MSG_ID_COMMAND_LONG: _command_long,
        dialect.MAVLINK_MSG_ID_COMMAND_INT: _command_int,
        dialect.MAVLINK_MSG_ID_COMMAND_ACK: _command_ack,
        dialect.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: _param_request_list,
        dialect.MAVLINK_MSG_ID_PARAM_REQUEST_READ: _param_request_read,
        dialect.MAVLINK_MSG_ID_PARAM_SET: _param_set,
        dialect.MAVLINK_MSG_ID_PAYLOAD_ARM_TARGET: _arm_target,
    },
    "source",
)
"""Messages from a sender: events that carry it (a :class:`Requester`)."""
_FIELDS = {msg_id: _field_values(msg_id) for msg_id in (*_VEHICLE_DECODERS, *_DECODERS)}
"""Field values off a pymavlink message, for the decoders (the pymavlink path)."""
_LEAN = lean_table([*_VEHICLE_DECODERS, *_DECODERS])
"""The messages a datagram may hold to be read without pymavlink (see ``MavlinkCodec.decode``):
those we decode that have no char field."""


# ---------------------------------------------------------------- transport


class MavlinkTransport:
    """Raw MAVLink bytes over a connection string; no parsing, no state.

    Parameters
    ----------
    url
        As pymavlink users know them: ``udpin:HOST:PORT`` (listen; replies go to the peers of a
        bounded, expiring table: :mod:`payload_ctrl.mavlink.udp_server`), ``udpout:HOST:PORT``,
        ``tcp:HOST:PORT``, ``tcpin:HOST:PORT``, or a serial ``DEVICE,BAUD`` (pymavlink's).
    """

    _READ_SIZE = 4096

    def __init__(self, url: str) -> None:
        self.url = url
        self.is_datagram = url.startswith(("udpin:", "udpout:", "udp:", "udpbcast:"))
        kwargs: dict[str, Any] = {}
        device = url
        if "," in url and not url.startswith(("udp", "tcp")):
            device, _, baud = url.rpartition(",")
            if not baud.isdigit():
                raise ConfigError(f"serial MAVLink url {url!r}: baud rate must be a number")
            kwargs["baud"] = int(baud)
        self.peer_table: PeerTable | None = None
        """The UDP server's peers (``udpin:``); None for other connections."""
        try:
            if url.startswith(("udpin:", "udp:")):
                server = UdpServer(url.partition(":")[2])
                self.peer_table = server.table
                self._conn: Any = server
            else:
                self._conn = mavutil.mavlink_connection(device, **kwargs)
        except (OSError, ValueError) as exc:
            raise PortOpenError(f"cannot open MAVLink url {url!r}: {exc}") from exc

    def fileno(self) -> int | None:
        """The descriptor to wait on (select/poll), or None when there is none yet."""
        fd = self._conn.fd
        return None if fd is None else int(fd)

    def local_port(self) -> int | None:
        """The local port a UDP or TCP-listening transport is bound to (useful with port 0)."""
        sock: Any = getattr(self._conn, "listen", None) or getattr(self._conn, "port", None)
        try:
            return int(sock.getsockname()[1])
        except (AttributeError, OSError, TypeError, IndexError):
            return None

    def recv(self) -> bytes:
        """Whatever has arrived (one datagram for UDP); empty when nothing is waiting."""
        data = self._conn.recv(self._READ_SIZE)
        return bytes(data) if data else b""

    def send(self, packet: bytes) -> None:
        """Send one packet (UDP server mode: to every peer in the table)."""
        self._conn.write(packet)

    def close(self) -> None:
        """Close the connection."""
        self._conn.close()
