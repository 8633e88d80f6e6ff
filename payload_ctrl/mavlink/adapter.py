"""The MAVLink codec, sans-I/O: bytes in -> typed events, typed outputs -> bytes.

The dialect is imported explicitly (``mavlink_defs.generated.payload_ctrl``, wire protocol 2.0);
nothing here reads pymavlink's dialect environment variables, and no ``MAVLink_*_message`` leaves
the codec. :class:`MavlinkCodec` parses with pymavlink's parser (:mod:`.parser`, with our
signature check), or plain datagrams with the lean reader of :mod:`payload_ctrl.mavlink.lean`
built on the dialect's own tables; the decoder table (:mod:`.decoders`) turns packets into
events; it packs with the encoders (:mod:`.encoders`), through the lean writer on an unsigned
link. The I/O edge that moves the bytes is :class:`.transport.MavlinkTransport`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.core.events import Requester
from payload_ctrl.errors import ConfigError, InvalidInputError
from payload_ctrl.mavlink.decoders import DECODERS, FIELDS, LEAN, VEHICLE_DECODERS, DecodedEvent
from payload_ctrl.mavlink.encoders import ENCODERS
from payload_ctrl.mavlink.lean import ParsedPacket, pack_unsigned, read_datagram
from payload_ctrl.mavlink.messages import LinkDrop, MavlinkOut
from payload_ctrl.mavlink.parser import CheckedMAVLink
from payload_ctrl.mavlink.signing import ReplayGuard, SigningConfig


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
        self._mav = CheckedMAVLink(sysid, compid)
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
        self._vehicle_decoders = VEHICLE_DECODERS
        self._decoders = DECODERS
        self._encoders = ENCODERS
        self._lean = LEAN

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
            values = FIELDS.get(msg_id)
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
        :data:`~payload_ctrl.mavlink.decoders.FIELDS` takes them off a pymavlink message); else
        the pymavlink message (a negative id: pymavlink's bad data, a drop).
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
        mav = self._mav
        msg = encoder(mav, out)
        # unsigned: the lean writer, byte for byte pymavlink's pack (tests/mavlink/test_lean_pack)
        lean = (
            None
            if mav.signing.sign_outgoing
            else pack_unsigned(msg, mav.seq, mav.srcSystem, mav.srcComponent)
        )
        packet = lean if lean is not None else bytes(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
        return packet
