"""The codec's lean datagram path gives exactly what its pymavlink path gives, for any input.

Two codecs get the same calls: one through ``decode`` (lean path where it applies), one through
``_decode_reference`` (pymavlink's parser only). Events (compared by repr, so NaN equals NaN and
-0.0 differs from 0.0), counters and the parser's buffered bytes must agree after every call.
"""

import struct
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.mavlink import adapter
from payload_ctrl.mavlink.adapter import MavlinkCodec
from payload_ctrl.mavlink.lean import lean_table, read_datagram
from payload_ctrl.mavlink.signing import SigningConfig

SYSID = 1
LEAN_IDS = {0, 21, 30, 31, 32, 75, 76, 77, 110, 286, 412, dialect.MAVLINK_MSG_ID_PAYLOAD_ARM_TARGET}
"""The messages the codec decodes that have no char field (PARAM_REQUEST_READ and PARAM_SET,
with their char[16] param_id, are left to pymavlink)."""
LEAN = lean_table(sorted(LEAN_IDS))
SENDERS = [(1, 1), (1, 1), (1, 2), (2, 1), (255, 190)]
"""Our system's autopilot (the only source of vehicle data) more often than the others."""
UNKNOWN_ID = 54999
KEY = bytes(range(32))

_INT_RANGES = {
    "uint8_t": (0, 2**8 - 1),
    "int8_t": (-(2**7), 2**7 - 1),
    "uint16_t": (0, 2**16 - 1),
    "int16_t": (-(2**15), 2**15 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}


def scalar(field_type: str) -> st.SearchStrategy[Any]:
    """Any value of a MAVLink field type: NaN, infinities, -0.0, extreme integers."""
    if field_type == "float":
        return st.floats(width=32)
    if field_type == "double":
        return st.floats()
    low, high = _INT_RANGES[field_type]
    return st.one_of(st.sampled_from([low, high, 0]), st.integers(low, high))


def field_values(msg_id: int) -> st.SearchStrategy[list[Any]]:
    """Values for every field of ``msg_id`` in declared order (arrays as lists)."""
    cls = dialect.mavlink_map[msg_id]
    strategies = []
    for declared, field_type in enumerate(cls.fieldtypes):
        length = cls.lengths[cls.orders[declared]]
        value = scalar(field_type)
        strategies.append(
            value if length == 1 else st.lists(value, min_size=length, max_size=length)
        )
    return st.tuples(*strategies).map(list)


def frame(
    msg_id: int,
    payload: bytes,
    *,
    sender: tuple[int, int] = (255, 190),
    seq: int = 0,
    incompat: int = 0,
    crc_extra: int | None = None,
) -> bytes:
    """A MAVLink 2 packet around ``payload`` as it is (not trimmed), with pymavlink's CRC."""
    if crc_extra is None:
        crc_extra = dialect.mavlink_map[msg_id].crc_extra
    body = bytes([len(payload), incompat, 0, seq, *sender]) + msg_id.to_bytes(3, "little")
    body += payload
    return b"\xfd" + body + struct.pack("<H", dialect.x25crc(body + bytes([crc_extra])).crc)


@st.composite
def packed_message(draw: st.DrawFn, msg_ids: list[int]) -> bytes:
    """A message packed by pymavlink (MAVLink 2: trailing zero bytes of the payload dropped)."""
    msg_id = draw(st.sampled_from(msg_ids))
    mav = dialect.MAVLink(None, *draw(st.sampled_from(SENDERS)))
    mav.seq = draw(st.integers(0, 255))
    msg = dialect.mavlink_map[msg_id](*draw(field_values(msg_id)))
    return bytes(msg.pack(mav))


@st.composite
def raw_payload(draw: st.DrawFn) -> bytes:
    """A lean message with any payload bytes and a correct CRC: shorter than the message (zero
    padded), as long, or longer (a newer dialect's extensions: cut); any NaN bit pattern."""
    msg_id = draw(st.sampled_from(sorted(LEAN_IDS)))
    size = dialect.mavlink_map[msg_id].unpacker.size
    payload = draw(st.binary(max_size=min(255, size + 12)))
    return frame(
        msg_id, payload, sender=draw(st.sampled_from(SENDERS)), seq=draw(st.integers(0, 255))
    )


lean_packet = st.one_of(packed_message(sorted(LEAN_IDS)), raw_payload())


@st.composite
def odd_packet(draw: st.DrawFn) -> bytes:
    """A packet the lean path must leave to pymavlink."""
    kind = draw(
        st.sampled_from(["v1", "unknown", "ignored", "char", "signed", "incompat", "crc_extra"])
    )
    sender = draw(st.sampled_from(SENDERS))
    if kind == "v1":
        mav = dialect.MAVLink(None, *sender)
        msg_id = draw(st.sampled_from([0, 30, 76]))
        msg = dialect.mavlink_map[msg_id](*draw(field_values(msg_id)))
        return bytes(msg.pack(mav, force_mavlink1=True))
    if kind == "unknown":
        return frame(UNKNOWN_ID, draw(st.binary(max_size=20)), sender=sender, crc_extra=0)
    if kind == "ignored":  # valid, of no use to the component
        return draw(packed_message([dialect.MAVLINK_MSG_ID_SYS_STATUS, 2]))  # SYS_STATUS, TIME
    if kind == "char":  # decoded, but has a char field
        mav = dialect.MAVLink(None, *sender)
        return bytes(mav.param_set_encode(1, 50, b"ARM_A1_M", 0.5, 9).pack(mav))
    if kind == "signed":
        mav = dialect.MAVLink(None, *sender)
        mav.signing.secret_key = KEY
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = draw(st.integers(0, 2**40))
        msg_id = draw(st.sampled_from(sorted(LEAN_IDS)))
        return bytes(dialect.mavlink_map[msg_id](*draw(field_values(msg_id))).pack(mav))
    msg_id = draw(st.sampled_from(sorted(LEAN_IDS)))
    payload = draw(st.binary(min_size=1, max_size=40))
    if kind == "incompat":
        return frame(msg_id, payload, sender=sender, incompat=draw(st.integers(2, 255)))
    wrong = (dialect.mavlink_map[msg_id].crc_extra + draw(st.integers(1, 255))) % 256
    return frame(msg_id, payload, sender=sender, crc_extra=wrong)


@st.composite
def corrupted(draw: st.DrawFn, datagram: bytes) -> bytes:
    """``datagram`` with a flipped byte, cut short, with a garbage prefix, or as it is."""
    kind = draw(st.sampled_from(["flip", "cut", "prefix", "none"]))
    data = bytearray(datagram)
    if kind == "flip" and data:
        data[draw(st.integers(0, len(data) - 1))] ^= draw(st.integers(1, 255))
    elif kind == "cut" and data:
        data = data[: draw(st.integers(0, len(data) - 1))]
    elif kind == "prefix":
        data[:0] = draw(st.binary(min_size=1, max_size=12))
    return bytes(data)


clean_datagram = st.lists(lean_packet, min_size=1, max_size=4).map(b"".join)


@st.composite
def any_datagram(draw: st.DrawFn) -> bytes:
    """1-4 packets, mostly lean, some odd, perhaps corrupted afterwards."""
    packets = draw(st.lists(st.one_of(lean_packet, lean_packet, odd_packet()), max_size=4))
    return draw(corrupted(b"".join(packets)))


def pair() -> tuple[MavlinkCodec, MavlinkCodec]:
    return MavlinkCodec(SYSID, 50), MavlinkCodec(SYSID, 50)


def assert_same(lean: MavlinkCodec, reference: MavlinkCodec, data: bytes, boundary: bool) -> None:
    """One call into both codecs: same events, counters and parser backlog."""
    got = lean.decode(data, packet_boundary=boundary)
    want = reference._decode_reference(data, packet_boundary=boundary)
    assert [type(e) for e in got] == [type(e) for e in want]
    assert repr(got) == repr(want)
    assert lean.counters == reference.counters
    lean_mav, reference_mav = lean._mav, reference._mav
    assert lean_mav.buf[lean_mav.buf_index :] == reference_mav.buf[reference_mav.buf_index :]


# ---------------------------------------------------------------- equality


def test_the_lean_table_is_the_decoded_messages_without_char_fields():
    assert set(MavlinkCodec(SYSID, 50)._lean) == LEAN_IDS
    assert set(LEAN) == LEAN_IDS


@settings(max_examples=400, deadline=None)
@given(clean_datagram)
def test_plain_datagrams_take_the_lean_path_and_give_the_same(data):
    assert read_datagram(data, LEAN) is not None
    assert_same(*pair(), data, True)


@settings(max_examples=400, deadline=None)
@given(st.lists(lean_packet, min_size=1, max_size=4))
def test_lean_field_values_are_pymavlinks(packets):
    """Every field (also those no event carries, e.g. ATTITUDE_QUATERNION's repr_offset_q)."""
    lean = read_datagram(b"".join(packets), LEAN)
    assert lean is not None
    mav = dialect.MAVLink(None)
    for (msg_id, sysid, compid, values), packet in zip(lean, packets, strict=True):
        (msg,) = mav.parse_buffer(packet)
        header = msg._header
        assert (msg_id, sysid, compid) == (header.msgId, header.srcSystem, header.srcComponent)
        assert repr(list(values)) == repr([getattr(msg, name) for name in msg._fieldnames])


@settings(max_examples=800, deadline=None)
@given(any_datagram())
def test_any_datagram_gives_the_same(data):
    assert_same(*pair(), data, True)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(any_datagram(), st.booleans()), max_size=5))
def test_any_sequence_of_reads_gives_the_same(calls):
    """Stream reads (which may leave a partial packet in the parser) mixed with datagrams."""
    lean, reference = pair()
    for data, boundary in calls:
        assert_same(lean, reference, data, boundary)


# ---------------------------------------------------------------- when the lean path applies


@pytest.fixture
def lean_reads(monkeypatch: pytest.MonkeyPatch) -> list[bytes]:
    """The datagrams the codec handed to the lean reader."""
    reads: list[bytes] = []

    def spy(data: bytes, table: Any) -> Any:
        reads.append(data)
        return read_datagram(data, table)

    monkeypatch.setattr(adapter, "read_datagram", spy)
    return reads


def attitude_packet(sender: tuple[int, int] = (1, 1)) -> bytes:
    mav = dialect.MAVLink(None, *sender)
    return bytes(mav.attitude_encode(1500, 0.1, -0.2, 1.5, 0.01, 0.02, 0.03).pack(mav))


def test_lean_path_only_for_a_datagram_with_nothing_buffered(lean_reads):
    codec = MavlinkCodec(SYSID, 50)
    packet = attitude_packet()
    assert isinstance(codec.decode(packet)[0], AttitudeSample)  # a stream read
    assert codec.decode(packet[:20]) == []  # a partial packet waits in the parser
    assert lean_reads == []
    assert codec.decode(packet, packet_boundary=True)  # completes it (and garbage): pymavlink
    assert lean_reads == []
    assert isinstance(codec.decode(packet, packet_boundary=True)[0], AttitudeSample)
    assert lean_reads == [packet]


def test_no_lean_path_when_signing_is_configured(lean_reads):
    codec = MavlinkCodec(SYSID, 50, SigningConfig(KEY, required=False, initial_timestamp=10**12))
    assert isinstance(codec.decode(attitude_packet(), packet_boundary=True)[0], AttitudeSample)
    assert lean_reads == []


# ---------------------------------------------------------------- golden vector

GOLDEN_ATTITUDE = bytes.fromhex(
    "fd1800002a01011e000040e201000000003f000080be0000c03f0000003e000080bdd7c3"
)
"""ATTITUDE from 1/1, seq 42: time_boot_ms 123456, roll 0.5, pitch -0.25, yaw 1.5, rates 0.125,
-0.0625, 0.0 (the last 4 zero bytes trimmed: payload length 24 of 28)."""


def test_golden_attitude_datagram():
    assert read_datagram(GOLDEN_ATTITUDE, LEAN) is not None
    expected = [AttitudeSample(123.456, 0.5, -0.25, 1.5, 0.125, -0.0625, 0.0, 0.0, "ATTITUDE")]
    lean, reference = pair()
    assert lean.decode(GOLDEN_ATTITUDE, packet_boundary=True) == expected
    assert reference._decode_reference(GOLDEN_ATTITUDE, packet_boundary=True) == expected
    assert lean.counters == reference.counters
    assert lean.counters.packets == 1 and lean.counters.dropped == 0
