"""The lean datagram reader checks every packet's CRC: one wrong bit anywhere after the start
byte (payload, header or the CRC itself) sends the datagram to pymavlink, which drops it."""

import pytest

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.mavlink.adapter import MavlinkCodec
from payload_ctrl.mavlink.lean import lean_table, read_datagram
from payload_ctrl.mavlink.messages import LinkDrop

AUTOPILOT = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
ATTITUDE = bytes(AUTOPILOT.attitude_encode(1234, 0.1, -0.2, 3.0, 0.01, 0.02, 0.03).pack(AUTOPILOT))
TABLE = lean_table([dialect.MAVLINK_MSG_ID_ATTITUDE])


def test_the_plain_packet_takes_the_lean_path():
    (packet,) = read_datagram(ATTITUDE, TABLE) or []
    assert packet[:3] == (dialect.MAVLINK_MSG_ID_ATTITUDE, 1, 1)
    events = MavlinkCodec(1, 50).decode(ATTITUDE, packet_boundary=True)
    assert [type(e) for e in events] == [AttitudeSample]


@pytest.mark.parametrize("at", [1, 3, 4, 5, 6, 10, 20, -2, -1])
def test_one_flipped_bit_is_never_taken(at):
    bad = bytearray(ATTITUDE)
    bad[at] ^= 0x10
    assert read_datagram(bytes(bad), TABLE) is None
    codec = MavlinkCodec(1, 50)
    events = codec.decode(bytes(bad), packet_boundary=True)
    assert not any(isinstance(e, AttitudeSample) for e in events)
    assert codec.counters.packets == 0
    assert all(isinstance(e, LinkDrop) for e in events)


def test_a_bad_packet_after_a_good_one_sends_the_whole_datagram_to_pymavlink():
    bad = bytearray(ATTITUDE)
    bad[-1] ^= 0x01
    assert read_datagram(ATTITUDE + bytes(bad), TABLE) is None
    codec = MavlinkCodec(1, 50)
    events = codec.decode(ATTITUDE + bytes(bad), packet_boundary=True)
    assert [type(e) for e in events if not isinstance(e, LinkDrop)] == [AttitudeSample]
    assert codec.counters.bad_packet + codec.counters.garbage >= 1
