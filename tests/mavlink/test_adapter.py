"""The codec: golden bytes out, events in (whole, byte by byte, with garbage), signing."""

import math
import select
import struct
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.core.events import AttitudeSample, Requester, VehiclePosition
from payload_ctrl.errors import ConfigError, InvalidInputError
from payload_ctrl.estimation.angles import euler_to_quaternion, quaternion_to_euler
from payload_ctrl.mavlink.adapter import MavlinkCodec
from payload_ctrl.mavlink.decoders import _euler_or_nan
from payload_ctrl.mavlink.messages import (
    ArmStatusOut,
    CommandAckOut,
    CommandEnvelope,
    HeartbeatOut,
    HeartbeatSeen,
    LinkDrop,
    ParamSet,
    StatusTextOut,
    TargetReceived,
)
from payload_ctrl.mavlink.signing import SigningConfig, clock_timestamp, signing_from_key_file
from payload_ctrl.mavlink.transport import MavlinkTransport

GCS = Requester(255, 190)
KEY = bytes(range(32))


def x25(data: bytes) -> int:
    """CRC-16/MCRF4XX as the MAVLink spec writes it (independent of pymavlink)."""
    crc = 0xFFFF
    for byte in data:
        tmp = byte ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


def frame_v2(
    msg_id: int, payload: bytes, crc_extra: int, *, seq: int = 0, sysid: int = 1, compid: int = 50
) -> bytes:
    """A MAVLink 2 packet built from the spec: trailing zero bytes of the payload trimmed."""
    payload = payload.rstrip(b"\x00") or payload[:1]
    header = struct.pack("<BBBBBBB", len(payload), 0, 0, seq, sysid, compid, 0)[:6]
    header += struct.pack("<I", msg_id)[:3]
    body = header + payload
    return b"\xfd" + body + struct.pack("<H", x25(body + bytes([crc_extra])))


# ---------------------------------------------------------------- golden vectors out


def test_heartbeat_golden_bytes():
    codec = MavlinkCodec(1, 50)
    packet = codec.encode(HeartbeatOut(48, 8, 3))
    assert packet.hex() == "fd0900000001320000000000000030080003037323"
    payload = struct.pack("<IBBBBB", 0, 48, 8, 0, 3, 3)
    assert packet == frame_v2(0, payload, crc_extra=50)


def test_command_ack_golden_bytes_and_sequence_advances():
    codec = MavlinkCodec(1, 50)
    codec.encode(HeartbeatOut(48, 8, 3))
    packet = codec.encode(CommandAckOut(GCS, 47100, 5, 40))
    assert packet.hex() == "fd0a00000101324d0000fcb7052800000000ffbec164"
    payload = struct.pack("<HBBiBB", 47100, 5, 40, 0, 255, 190)
    assert packet == frame_v2(77, payload, crc_extra=143, seq=1)


def test_arm_status_bytes_follow_the_spec_field_order():
    out = ArmStatusOut(
        time_boot_ms=1234,
        arm_state=3,
        magnet_state=2,
        flags=0b1011,
        joints_rad=(0.1, 0.2, 0.3),
        goal_joints_rad=(0.4, 0.5, 0.6),
        end_effector_m=(0.2, -0.1, 0.15),
        phi_c_rad=-0.3,
        refusal_count=7,
        error_count=1,
        last_refusal=4,
        board_age_ms=20,
        attitude_age_ms=65535,
        controller_sysid=255,
        controller_compid=190,
        link_drop_count=9,
        roll_rad=0.25,
        pitch_rad=-0.125,
    )
    packet = MavlinkCodec(1, 50).encode(out)
    # Wire order: 4-byte fields by declaration, then 2-byte, then 1-byte (MAVLink sort); the
    # extension fields (roll, pitch) after them, as declared.
    payload = struct.pack(
        "<II3f3f3ffIIIHHBBBBBff",
        1234, 0b1011, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.2, -0.1, 0.15, -0.3, 7, 1, 9,
        20, 65535, 3, 2, 4, 255, 190, 0.25, -0.125,
    )  # fmt: skip
    assert packet == frame_v2(54101, payload, crc_extra=126)


def test_statustext_is_cut_to_fifty_characters():
    packet = MavlinkCodec(1, 50).encode(StatusTextOut(4, "x" * 80))
    (msg,) = dialect.MAVLink(None).parse_buffer(packet)
    assert msg.text == "x" * 50


def test_encode_refuses_what_it_cannot_encode():
    with pytest.raises(InvalidInputError):
        MavlinkCodec(1, 50).encode(GCS)  # type: ignore[arg-type]


def test_ids_are_checked():
    with pytest.raises(ConfigError):
        MavlinkCodec(0, 50)
    with pytest.raises(InvalidInputError):
        MavlinkCodec(1, 50).sysid = 300


# ---------------------------------------------------------------- events in


def gcs_mav(sysid: int = 255, compid: int = 190) -> Any:
    return dialect.MAVLink(None, srcSystem=sysid, srcComponent=compid)


def pack(mav: Any, msg: Any) -> bytes:
    data = bytes(msg.pack(mav))
    mav.seq = (mav.seq + 1) % 256
    return data


def sample_stream() -> list[bytes]:
    ap = gcs_mav(1, 1)
    gcs = gcs_mav()
    q = euler_to_quaternion(0.1, -0.2, 1.5)
    return [
        pack(ap, ap.heartbeat_encode(2, 3, 0, 0, 4)),
        pack(ap, ap.attitude_encode(1500, 0.1, -0.2, 1.5, 0.01, 0.02, 0.03)),
        pack(ap, ap.attitude_quaternion_encode(1510, *q, 0.01, 0.02, 0.03)),
        pack(ap, ap.local_position_ned_encode(1520, 1.0, 2.0, -3.0, 0.1, 0.2, 0.3)),
        pack(gcs, gcs.command_long_encode(1, 50, 47100, 2, 12, 1, 0, 0, 0.2, 0.0, 0.1)),
        pack(gcs, gcs.command_int_encode(1, 50, 20, 47101, 0, 0, 0, 0, 0, 0, 2000, -500, 0.1)),
        pack(gcs, gcs.param_set_encode(1, 50, b"ARM_A1_M", 0.12, 9)),
        pack(gcs, gcs.payload_arm_target_encode(1600, 1, 50, 12, 0.2, 0.0, 0.1, *[math.nan] * 3)),
        pack(ap, ap.sys_status_encode(*[0] * 13)),
    ]


def expected_events() -> list[Any]:
    q_roll, q_pitch, q_yaw = quaternion_to_euler(*euler_to_quaternion(0.1, -0.2, 1.5))
    return [
        HeartbeatSeen(Requester(1, 1), 2, 3, 4),
        ("att", AttitudeSample(1.5, 0.1, -0.2, 1.5, 0.01, 0.02, 0.03)),
        ("att", AttitudeSample(1.51, q_roll, q_pitch, q_yaw, 0.01, 0.02, 0.03, 0.0,
                               "ATTITUDE_QUATERNION")),
        ("pos", VehiclePosition(1.52, (1.0, 2.0, -3.0), (0.1, 0.2, 0.3))),
        CommandEnvelope(GCS, 1, 50, 47100, (12, 1, 0, 0, 0.2, 0.0, 0.1), 2, None),
        CommandEnvelope(GCS, 1, 50, 47101, (0, 0, 0, 0, 2000.0, -500.0, 0.1), 0, 20),
        ParamSet(GCS, 1, 50, "ARM_A1_M", 0.12, 9),
        TargetReceived(GCS, 1, 50, 12, (0.2, 0.0, 0.1), (math.nan,) * 3, 1.6),
    ]  # fmt: skip


def assert_events(events: list[Any]) -> None:
    expected = expected_events()
    assert len(events) == len(expected)
    for got, want in zip(events, expected, strict=True):
        if isinstance(want, tuple):
            want = want[1]
            assert type(got) is type(want)
            for name in want.__slots__:
                a, b = getattr(got, name), getattr(want, name)
                assert a == pytest.approx(b, abs=1e-6) if isinstance(b, float | tuple) else a == b
        elif isinstance(want, TargetReceived):
            assert got.position_m == pytest.approx(want.position_m, abs=1e-6)
            assert all(math.isnan(v) for v in got.velocity_m_s)
            assert (got.source, got.frame, got.time_boot_s) == (want.source, 12, want.time_boot_s)
        elif isinstance(want, CommandEnvelope | ParamSet):
            assert type(got) is type(want)
            for name in want.__slots__:
                a, b = getattr(got, name), getattr(want, name)
                assert a == pytest.approx(b, abs=1e-6) if isinstance(b, float | tuple) else a == b
        else:
            assert got == want


def test_vehicle_data_only_from_our_systems_autopilot():
    spoofer, other_vehicle = gcs_mav(255, 190), gcs_mav(2, 1)
    codec = MavlinkCodec(1, 50)
    for mav in (spoofer, other_vehicle):
        packet = pack(mav, mav.attitude_encode(1500, 0.5, 0.5, 0.5, 0, 0, 0))
        assert codec.decode(packet) == []
    assert codec.counters.foreign_vehicle_data == 2
    codec.sysid = 2  # latched to system 2's autopilot
    assert isinstance(codec.decode(pack(other_vehicle, other_vehicle.attitude_encode(
        1500, 0.5, 0.5, 0.5, 0, 0, 0)))[0], AttitudeSample)  # fmt: skip


def test_decode_whole_stream():
    codec = MavlinkCodec(1, 50)
    events = codec.decode(b"".join(sample_stream()))
    assert_events(events)
    assert codec.counters.packets == 9
    assert codec.counters.ignored == 1  # SYS_STATUS: valid, of no use here
    assert codec.counters.dropped == 0


def test_decode_byte_by_byte():
    codec = MavlinkCodec(1, 50)
    events = []
    for byte in b"".join(sample_stream()):
        events.extend(codec.decode(bytes([byte])))
    assert_events(events)


def test_decode_with_leading_and_trailing_garbage_counts_it():
    codec = MavlinkCodec(1, 50)
    events = codec.decode(b"\x00\x11garbage" + b"".join(sample_stream()) + b"\x01\x02")
    drops = [e for e in events if isinstance(e, LinkDrop)]
    assert_events([e for e in events if not isinstance(e, LinkDrop)])
    assert drops and all(d.reason == "garbage" for d in drops)
    assert codec.counters.garbage == len(drops)


def test_corrupt_packet_is_counted_and_the_next_one_decoded():
    good = sample_stream()[0]
    bad = bytearray(good)
    bad[12] ^= 0xFF
    codec = MavlinkCodec(1, 50)
    events = codec.decode(bytes(bad) + good)
    assert events[0] == LinkDrop("bad_packet")
    assert isinstance(events[1], HeartbeatSeen)
    assert codec.counters.bad_packet == 1


def test_unknown_message_id_is_counted_not_decoded():
    packet = frame_v2(54999, b"\x01\x02", crc_extra=0, sysid=255, compid=190)
    codec = MavlinkCodec(1, 50)
    assert codec.decode(packet) == [LinkDrop("unknown_id")]
    assert codec.counters.unknown_id == 1


def test_datagram_boundary_drops_a_partial_packet_instead_of_eating_the_next():
    good = sample_stream()[0]
    codec = MavlinkCodec(1, 50)
    assert codec.decode(good[:7], packet_boundary=True) == [LinkDrop("garbage")]
    assert isinstance(codec.decode(good, packet_boundary=True)[0], HeartbeatSeen)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=600))
def test_random_bytes_never_raise_and_never_make_commands(data):
    codec = MavlinkCodec(1, 50)
    events = codec.decode(data, packet_boundary=True)
    assert all(isinstance(e, LinkDrop) for e in events)
    assert isinstance(codec.decode(sample_stream()[4])[0], CommandEnvelope)


# ---------------------------------------------------------------- signing


def signed_mav(key: bytes, sysid: int = 255, compid: int = 190, timestamp: int = 10**12) -> Any:
    mav = gcs_mav(sysid, compid)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = timestamp
    return mav


def heartbeat_from(mav: Any) -> bytes:
    return pack(mav, mav.heartbeat_encode(6, 8, 0, 0, 4))


def test_signed_packet_accepted_and_replay_refused():
    codec = MavlinkCodec(1, 50, SigningConfig(KEY, required=True, initial_timestamp=10**12))
    packet = heartbeat_from(signed_mav(KEY))
    assert isinstance(codec.decode(packet)[0], HeartbeatSeen)
    assert codec.decode(packet) == [LinkDrop("replayed")]
    assert codec.counters.replayed == 1


def test_refusal_reasons_stay_in_order_within_one_read():
    codec = MavlinkCodec(1, 50, SigningConfig(KEY, required=True, initial_timestamp=10**12))
    good = heartbeat_from(signed_mav(KEY))
    stream = good + heartbeat_from(signed_mav(bytes(32))) + good + heartbeat_from(gcs_mav())
    events = codec.decode(stream)
    assert isinstance(events[0], HeartbeatSeen)
    assert events[1:] == [
        LinkDrop("bad_signature"),
        LinkDrop("replayed"),
        LinkDrop("unsigned_refused"),
    ]


def test_wrong_key_and_unsigned_refused_when_required():
    codec = MavlinkCodec(1, 50, SigningConfig(KEY, required=True, initial_timestamp=10**12))
    assert codec.decode(heartbeat_from(signed_mav(bytes(32)))) == [LinkDrop("bad_signature")]
    assert codec.decode(heartbeat_from(gcs_mav())) == [LinkDrop("unsigned_refused")]
    assert (codec.counters.bad_signature, codec.counters.unsigned_refused) == (1, 1)


def test_forgery_with_a_future_timestamp_does_not_lock_out_the_sender():
    codec = MavlinkCodec(1, 50, SigningConfig(KEY, required=True, initial_timestamp=10**12))
    forged = heartbeat_from(signed_mav(bytes(32), timestamp=10**15))
    assert codec.decode(forged) == [LinkDrop("bad_signature")]
    assert isinstance(codec.decode(heartbeat_from(signed_mav(KEY)))[0], HeartbeatSeen)


def test_optional_signing_accepts_unsigned_but_not_wrongly_signed():
    codec = MavlinkCodec(1, 50, SigningConfig(KEY, required=False, initial_timestamp=10**12))
    assert isinstance(codec.decode(heartbeat_from(gcs_mav()))[0], HeartbeatSeen)
    assert codec.decode(heartbeat_from(signed_mav(bytes(32)))) == [LinkDrop("bad_signature")]


def test_a_packet_accepted_before_a_restart_is_refused_after_it(tmp_path: Path):
    key = tmp_path / "link.key"
    key.write_bytes(KEY)
    now = 1_700_000_000.0
    sender = signed_mav(KEY, timestamp=clock_timestamp(now))
    captured = heartbeat_from(sender)
    first = MavlinkCodec(1, 50, signing_from_key_file(key, required=True, unix_time_s=now))
    assert isinstance(first.decode(captured)[0], HeartbeatSeen)
    # killed without a word (no timestamp stored at exit), started again 25 s later
    again = MavlinkCodec(1, 50, signing_from_key_file(key, required=True, unix_time_s=now + 25))
    assert again.decode(captured) == [LinkDrop("replayed")]
    assert again.counters.replayed == 1
    # a sender that takes over our timestamp (as the spec says) is heard again at once
    sender.signing.timestamp = max(sender.signing.timestamp, again.signing_timestamp)
    assert isinstance(again.decode(heartbeat_from(sender))[0], HeartbeatSeen)
    assert again.replay_guard.save_errors == 0


def test_outgoing_packets_are_signed_with_advancing_timestamps():
    codec = MavlinkCodec(1, 50, SigningConfig(KEY, required=True, initial_timestamp=5000))
    receiver = signed_mav(KEY)
    receiver.signing.timestamp = 0
    receiver.signing.allow_unsigned_callback = lambda _m, _i: False
    for _ in range(3):
        packet = codec.encode(HeartbeatOut(48, 8, 3))
        assert packet[2] & 0x01  # MAVLINK_IFLAG_SIGNED
        (msg,) = receiver.parse_buffer(packet)
        assert msg.get_type() == "HEARTBEAT" and msg._signed
    assert codec.signing_timestamp == 5003


# ---------------------------------------------------------------- conversions and transport


@given(
    st.floats(-3.1, 3.1),
    st.floats(-1.55, 1.55),
    st.floats(-3.1, 3.1),
    st.floats(0.1, 10.0),
)
def test_quaternion_round_trip(roll, pitch, yaw, scale):
    q = tuple(scale * c for c in euler_to_quaternion(roll, pitch, yaw))
    assert quaternion_to_euler(*q) == pytest.approx((roll, pitch, yaw), abs=1e-6)


def test_quaternion_of_known_rotations():
    s = math.sqrt(0.5)
    assert quaternion_to_euler(1, 0, 0, 0) == (0.0, 0.0, 0.0)
    assert quaternion_to_euler(s, 0, 0, s) == pytest.approx((0, 0, math.pi / 2))
    assert quaternion_to_euler(s, s, 0, 0) == pytest.approx((math.pi / 2, 0, 0))
    assert all(math.isnan(v) for v in _euler_or_nan(0, 0, 0, 0))
    assert all(math.isnan(v) for v in _euler_or_nan(math.nan, 0, 0, 1))


def test_transport_urls_round_trip_bytes_over_udp_and_tcp():
    server = MavlinkTransport("udpin:127.0.0.1:0")
    client = MavlinkTransport(f"udpout:127.0.0.1:{server.local_port()}")
    server_fd, client_fd = server.fileno(), client.fileno()
    assert server_fd is not None and client_fd is not None
    client.send(b"\xfd\x01")
    select.select([server_fd], [], [], 1.0)
    assert server.recv() == b"\xfd\x01"
    server.send(b"back")  # to every peer heard from
    select.select([client_fd], [], [], 1.0)
    assert client.recv() == b"back"
    for t in (server, client):
        t.close()
    listener = MavlinkTransport("tcpin:127.0.0.1:0")
    port = listener.local_port()
    listener_fd = listener.fileno()
    assert listener_fd is not None
    tcp = MavlinkTransport(f"tcp:127.0.0.1:{port}")
    tcp.send(b"hello")
    got = b""
    for _ in range(100):
        got += listener.recv()
        if got:
            break
        select.select([listener_fd], [], [], 0.05)
    assert got == b"hello"
    tcp.close()
    listener.close()


def test_bad_serial_url_is_a_config_error():
    with pytest.raises(ConfigError):
        MavlinkTransport("/dev/does-not-exist,fast")
    with pytest.raises(ConfigError):
        MavlinkTransport("/dev/does-not-exist,57600")


def test_fast_attitude_is_the_same_object_as_the_constructor_makes():
    mav = gcs_mav(1, 1)
    packet = pack(mav, mav.attitude_encode(2500, 0.5, -0.25, 3.0, 0.125, 0.0625, -1.0))
    (sample,) = MavlinkCodec(1, 50).decode(packet)
    assert sample == AttitudeSample(2.5, 0.5, -0.25, 3.0, 0.125, 0.0625, -1.0)
    assert hash(sample) == hash(AttitudeSample(2.5, 0.5, -0.25, 3.0, 0.125, 0.0625, -1.0))
