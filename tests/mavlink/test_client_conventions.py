"""What real clients need of the component (MAVSDK 4.1, MAVProxy 1.8.75, QGroundControl).

Sans-I/O; the real clients run against the real process in tests/clients/.
"""

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from payload_ctrl.core.events import MagnetRequest, RequestState, RequestUpdate, Tick
from payload_ctrl.mavlink.adapter import MavlinkCodec
from payload_ctrl.mavlink.ids import MavResult
from payload_ctrl.mavlink.messages import (
    AutopilotVersionOut,
    CommandAckOut,
    HeartbeatSeen,
    ParamErrorOut,
    ParamRequestRead,
    ParamSet,
    ParamValueOut,
    StatusTextOut,
)
from payload_ctrl.mavlink.params_protocol import ParamEncoding, decode_value, encode_value
from tests.mavlink.test_component import GCS, PARK, acks, cmd, make, of, requests

GRIPPER = 211
NAN = math.nan
INT32, REAL32, UINT8 = 6, 9, 1
ARDUPILOT, PX4, INVALID = 3, 12, 8
BYTEWISE_CAP, C_CAST_CAP = 16, 131072


def autopilot(kind: int) -> HeartbeatSeen:
    return HeartbeatSeen(GCS.__class__(1, 1), 2, kind, 4)


# ---------------------------------------------------------------- command answers


def test_gripper_gets_only_its_final_answer_by_default():
    comp = make()
    outs = comp.step(1.0, cmd(GRIPPER, 50, 1))
    (req,) = of(outs, MagnetRequest)
    assert acks(comp.step(1.0, RequestUpdate(req.request_id, RequestState.IN_PROGRESS))) == []
    quiet = []
    for t in (1.3, 1.6, 2.0):
        quiet += acks(comp.step(t, Tick()))
    assert quiet == []  # no IN_PROGRESS repeats either
    retransmitted = comp.step(1.5, cmd(GRIPPER, 50, 1))  # MAVSDK re-sends after 0.5 s
    assert acks(retransmitted) == [] and not requests(retransmitted)
    assert acks(comp.step(2.1, RequestUpdate(req.request_id, RequestState.DONE))) == [(0, 100)]


def test_gripper_progress_style_sends_in_progress_first():
    comp = make(gripper_ack="progress")
    (req,) = of(comp.step(1.0, cmd(GRIPPER, 50, 1)), MagnetRequest)
    first = comp.step(1.0, RequestUpdate(req.request_id, RequestState.IN_PROGRESS))
    assert acks(first) == [(MavResult.IN_PROGRESS, 255)]
    assert acks(comp.step(1.5, cmd(GRIPPER, 50, 1))) == [(MavResult.IN_PROGRESS, 255)]


def test_a_retransmission_of_the_running_command_is_answered_as_it():
    comp = make()
    (req,) = requests(comp.step(1.0, cmd(PARK)))
    comp.step(1.0, RequestUpdate(req.request_id, RequestState.IN_PROGRESS, progress_pct=40))
    again = comp.step(1.5, cmd(PARK))  # confirmation 0, as MAVSDK re-sends
    assert acks(again) == [(MavResult.IN_PROGRESS, 40)] and not requests(again)
    comp.step(1.6, RequestUpdate(req.request_id, RequestState.DONE))
    rerun = comp.step(5.0, cmd(PARK))  # finished, confirmation 0: a new command
    assert requests(rerun)


def test_unset_as_nan_or_zero_is_the_same_command():
    comp = make()
    (_req,) = of(comp.step(1.0, cmd(GRIPPER, 1, 1, NAN, NAN, NAN, NAN, NAN)), MagnetRequest)
    again = comp.step(1.5, cmd(GRIPPER, 1, 1, 0, 0, 0, 0, 0))  # MAVSDK after an ArduPilot HB
    assert acks(again) == [] and not requests(again)
    assert comp.counters.retries_answered == 1


def test_config_refuses_unknown_styles():
    with pytest.raises(Exception, match="gripper_ack"):
        make(gripper_ack="sometimes")
    with pytest.raises(Exception, match="param_encoding"):
        make(param_encoding="utf8")


# ---------------------------------------------------------------- parameters


def read(comp, name: str):
    (value,) = of(comp.step(3.0, ParamRequestRead(GCS, 1, 50, name, -1)), ParamValueOut)
    return value


def capabilities(comp):
    outs = comp.step(3.0, cmd(512, 148))
    assert acks(outs) == [(0, 0)]
    (version,) = of(outs, AutopilotVersionOut)
    return version.capabilities


def test_integers_are_bytewise_int32_unless_the_autopilot_is_ardupilot():
    comp = make()
    compid, instance = read(comp, "MAV_COMPID"), read(comp, "GRIP_INSTANCE")
    assert struct.pack("<f", compid.value) == struct.pack("<i", 50)
    assert (compid.param_type, instance.param_type) == (INT32, INT32)  # UINT8 travels as INT32
    assert capabilities(comp) & (BYTEWISE_CAP | C_CAST_CAP) == BYTEWISE_CAP
    comp.step(3.0, autopilot(PX4))
    assert struct.pack("<f", read(comp, "MAV_COMPID").value) == struct.pack("<i", 50)
    comp.step(3.0, autopilot(ARDUPILOT))
    assert read(comp, "MAV_COMPID").value == 50.0
    assert read(comp, "ARM_A1_M").param_type == REAL32
    assert capabilities(comp) & (BYTEWISE_CAP | C_CAST_CAP) == C_CAST_CAP
    assert comp.param_encoding is ParamEncoding.C_CAST


def test_only_the_autopilot_component_decides_the_encoding():
    comp = make()
    comp.step(3.0, autopilot(ARDUPILOT))
    comp.step(3.0, HeartbeatSeen(GCS.__class__(1, 191), 18, 0, 4))  # a companion, GENERIC
    assert comp.param_encoding is ParamEncoding.C_CAST


def test_broadcast_requests_for_what_the_autopilot_sends_are_left_to_it():
    comp = make()
    for msg_id in (0, 148):  # HEARTBEAT, AUTOPILOT_VERSION
        outs = comp.step(3.0, cmd(512, msg_id, target=(1, 0)))
        assert acks(outs) == [] and not of(outs, AutopilotVersionOut)
    assert acks(comp.step(3.0, cmd(512, 54101, target=(1, 0)))) == [(0, 0)]


def test_a_fixed_encoding_ignores_the_autopilot():
    comp = make(param_encoding="bytewise")
    comp.step(3.0, autopilot(ARDUPILOT))
    assert comp.param_encoding is ParamEncoding.BYTEWISE


def test_sets_are_read_in_the_encoding_and_a_real32_set_of_an_integer_is_its_number():
    comp = make()
    (bits,) = struct.unpack("<f", struct.pack("<i", 60))
    (value,) = of(comp.step(3.0, ParamSet(GCS, 1, 50, "MAV_COMPID", bits, INT32)), ParamValueOut)
    assert struct.pack("<f", value.value) == struct.pack("<i", 60)
    (value,) = of(comp.step(3.0, ParamSet(GCS, 1, 50, "MAV_COMPID", 61.0, REAL32)), ParamValueOut)
    assert struct.pack("<f", value.value) == struct.pack("<i", 61)
    comp.step(3.0, autopilot(ARDUPILOT))
    (value,) = of(comp.step(3.0, ParamSet(GCS, 1, 50, "MAV_COMPID", 62.0, INT32)), ParamValueOut)
    assert value.value == 62.0


def test_unknown_name_read_gets_param_error():
    comp = make()
    outs = comp.step(3.0, ParamRequestRead(GCS, 1, 50, "NOPE", -1))
    assert [(e.name, e.error, e.target) for e in of(outs, ParamErrorOut)] == [("NOPE", 1, GCS)]
    assert [t.text for t in of(outs, StatusTextOut)] == ["no parameter NOPE"]


@settings(derandomize=True, max_examples=300)
@given(
    st.integers(-(2**31), 2**31 - 1).filter(
        lambda i: (
            not (0x7F800001 <= i & 0xFFFFFFFF <= 0x7FBFFFFF)
            and not (0xFF800001 <= i & 0xFFFFFFFF <= 0xFFBFFFFF)
        )
    ),
    st.sampled_from(list(ParamEncoding)),
)
def test_integers_survive_the_codec_in_both_encodings(value: int, encoding: ParamEncoding):
    codec = MavlinkCodec(1, 50)
    wire = encode_value(float(value), INT32, encoding)
    packet = codec.encode(ParamValueOut("X", wire, INT32, 1, 0))
    (msg,) = codec._mav.parse_buffer(packet)
    back = decode_value(msg.param_value, INT32, INT32, encoding)
    if encoding is ParamEncoding.C_CAST:
        assert back == float(struct.unpack("<f", struct.pack("<f", float(value)))[0])
    else:
        assert back == value


def test_bytewise_small_types_and_bits_that_are_no_integer():
    (b,) = struct.unpack("<f", bytes((200, 0, 0, 0)))
    assert decode_value(b, UINT8, UINT8, ParamEncoding.BYTEWISE) == 200.0
    assert decode_value(math.inf, INT32, REAL32, ParamEncoding.BYTEWISE) == math.inf


# ---------------------------------------------------------------- STATUSTEXT chunks


def test_long_texts_go_as_chunks_that_mavproxy_joins():
    comp = make()
    reason = "MOVE: out of reach: 0.508 m from joint 2, links reach 0.470 m at most"
    (req,) = requests(comp.step(1.0, cmd(PARK)))
    outs = comp.step(1.1, RequestUpdate(req.request_id, RequestState.FAILED, text=reason[6:]))
    chunks = of(outs, StatusTextOut)
    assert [c.chunk_seq for c in chunks] == [0, 1]
    assert len({c.text_id for c in chunks}) == 1 and chunks[0].text_id != 0
    assert "".join(c.text for c in chunks) == "PARK: " + reason[6:]
    assert len(chunks[0].text) == 50 and len(chunks[1].text) < 50
    comp2 = make()
    (req,) = requests(comp2.step(1.0, cmd(PARK)))
    hundred = comp2.step(  # "PARK: " + 94: 100 characters
        1.1, RequestUpdate(req.request_id, RequestState.FAILED, text="x" * 94)
    )
    assert [len(c.text) for c in of(hundred, StatusTextOut)] == [50, 50, 0]  # empty last chunk
    short = comp2.step(2.0, cmd(PARK))
    assert all(c.text_id == 0 for c in of(short, StatusTextOut))


def test_acks_name_the_sender():
    comp = make()
    (ack,) = of(comp.step(1.0, cmd(512, 148)), CommandAckOut)
    assert ack.target == GCS
