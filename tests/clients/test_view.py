"""ArmView from real encoded-and-parsed packets, and the user actions' commands."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.core.events import Requester
from payload_ctrl.ground.view import ArmView, command_args, padded, parse_address
from payload_ctrl.kinematics.frames import level_to_body
from payload_ctrl.mavlink.adapter import MavlinkCodec
from payload_ctrl.mavlink.messages import (
    ArmStatusOut,
    CommandAckOut,
    DebugVectOut,
    HeartbeatOut,
    NamedValueIntOut,
    StatusTextOut,
)
from payload_ctrl.vectors import NAN3

GCS = Requester(255, 190)
ARM_BEAT = HeartbeatOut(48, 8, 3)
"""A gripper's HEARTBEAT (MAV_TYPE_GRIPPER, MAV_AUTOPILOT_INVALID, STANDBY)."""


def heard(*outs, sender=(1, 50)):
    """The messages as a ground station parses them, sent by ``sender``."""
    codec = MavlinkCodec(*sender)
    parser = dialect.MAVLink(None)
    return [parser.parse_buffer(codec.encode(o))[0] for o in outs]


def status(ee=(0.1, 0, 0.2), roll=math.nan, pitch=math.nan, state=2):
    return ArmStatusOut(
        1, state, 2, 8, (0.1, 0.2, 0.3), NAN3, ee, 0.0, 0, 0, 4, 5, 5, 255, 190, 0, roll, pitch
    )


def test_the_view_follows_status_answers_and_texts():
    view = ArmView(own=(255, 190))
    reason = "MOVE: out of reach: 0.508 m from joint 2, links reach 0.470 m at most"
    msgs = heard(
        ARM_BEAT,
        status(),
        CommandAckOut(GCS, 47100, 2, 0, 4),
        StatusTextOut(4, reason[:50], 9, 0),
        StatusTextOut(4, reason[50:], 9, 1),
    )
    lines = [view.absorb(10.0, m).line for m in msgs]
    assert view.target == (1, 50)
    assert (view.arm_state, view.magnet, view.controller) == ("IDLE", "ON", (255, 190))
    assert view.last_refusal == "OUT_OF_REACH" and view.status_source == "PAYLOAD_ARM_STATUS"
    assert lines[2] == "move: DENIED (OUT_OF_REACH)"
    assert lines[3] is None and lines[4] == reason == view.last_reason
    assert view.link_ok(11.0) and not view.link_ok(20.0)
    assert "arm IDLE magnet ON control 255/190 link ok" in view.status_line(11.0)


def test_the_mirror_through_an_autopilot():
    view = ArmView()
    for m in heard(
        ARM_BEAT,
        NamedValueIntOut(0, "PC_STATE", 3 | 0 << 8 | 13 << 16),
        NamedValueIntOut(0, "PC_CTRL", 255 << 8 | 190),
        DebugVectOut(0, "PC_EE", (0.1, 0.0, 0.2)),
        DebugVectOut(0, "PC_ATT", (0.26, -0.1, math.nan)),
    ):
        view.absorb(1.0, m)
    assert (view.arm_state, view.magnet, view.last_refusal) == ("MOVING", "OFF", "BUSY")
    assert view.controller == (255, 190) and view.status_source == "mirror"
    assert view.end_effector_m == pytest.approx((0.1, 0.0, 0.2))
    assert view.attitude_rad == pytest.approx((0.26, -0.1))


def test_a_second_gripper_never_takes_the_arms_place():
    """Another gripper's heartbeats (a second arm, or anyone) are counted and said once; the
    view stays bound to the first arm heard and takes nothing else of theirs."""
    view = ArmView(own=(255, 190))
    (ours,) = heard(ARM_BEAT)
    intruder = heard(ARM_BEAT, status(state=5), CommandAckOut(GCS, 47103, 0), sender=(2, 50))
    assert view.absorb(0.0, ours).line is None and view.target == (1, 50)
    first = view.absorb(0.5, intruder[0]).line
    assert first is not None and "2/50" in first and "bound to 1/50" in first
    for t in range(1, 11):
        assert view.absorb(t + 0.5, intruder[0]).line is None  # said once
        view.absorb(t + 0.5, intruder[1])
        assert view.absorb(t + 0.6, intruder[2]).answer is None
        view.absorb(float(t), ours)
    assert view.target == (1, 50) and view.others == {(2, 50): 11}
    assert view.arm_state == "UNKNOWN" and view.answers == {}  # nothing of the intruder's
    assert "OTHER GRIPPERS 1" in view.status_line(10.0) and view.others_text() == "2/50 (11)"


def test_a_named_arm_is_bound_before_it_is_heard():
    view = ArmView(target=(1, 50))
    view.absorb(0.0, heard(ARM_BEAT, sender=(2, 50))[0])
    assert view.target == (1, 50) and (2, 50) in view.others
    assert parse_address("7/51") == (7, 51)
    for bad in ("7", "7/0", "256/50", "a/b", "1/50/2", ""):
        with pytest.raises(ValueError):
            parse_address(bad)


def test_an_answer_to_another_station_is_not_ours():
    view = ArmView(own=(255, 191))
    msgs = heard(ARM_BEAT, CommandAckOut(Requester(255, 190), 47100, 1, 0, 13))
    assert [view.absorb(0.0, m) for m in msgs][1] == (None, None)
    assert view.answers == {} and view.foreign_acks == 1
    (mine,) = heard(CommandAckOut(Requester(255, 191), 47100, 5, 40))
    answer = view.absorb(0.1, mine).answer
    assert answer is not None and (answer.command, answer.result) == (47100, 5)


@given(
    roll=st.floats(-0.6, 0.6),
    pitch=st.floats(-0.6, 0.6),
    ee=st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)),
)
def test_the_level_point_is_the_one_the_arm_turns_back_into_its_own(roll, pitch, ee):
    """The controller turns a level target into the arm frame with ``level_to_body`` and the
    attitude it reports: the view's level point of the end effector comes back to it."""
    view = ArmView()
    view.absorb(0.0, heard(ARM_BEAT)[0])
    view.absorb(0.0, heard(status(ee=ee, roll=roll, pitch=pitch))[0])
    level = view.level_end_effector()
    assert level is not None
    back = level_to_body(level, view.attitude_rad[0], view.attitude_rad[1])
    assert back == pytest.approx(view.end_effector_m, abs=1e-9)


def test_no_level_point_without_the_arms_attitude():
    view = ArmView()
    view.absorb(0.0, heard(ARM_BEAT)[0])
    view.absorb(0.0, heard(status())[0])  # roll and pitch NaN: the arm has no attitude
    assert view.position_known() and view.level_end_effector() is None


def test_messages_from_others_are_not_the_arm():
    view = ArmView()
    codec = MavlinkCodec(1, 1)
    parser = dialect.MAVLink(None)
    (autopilot,) = parser.parse_buffer(codec.encode(HeartbeatOut(2, 3, 4)))
    assert view.absorb(1.0, autopilot).line is None and view.target is None


def test_actions_become_commands():
    assert command_args("move", "0.1", "0", "0.2") == (47100, (12.0, 0, 0, 0, 0.1, 0.0, 0.2))
    assert command_args("hold", "0.1", "0", "0.2", "level")[1][0] == 20.0
    assert command_args("control", "takeover") == (47104, (1.0, 1.0))
    assert command_args("grab") == (211, (0.0, 1.0))
    assert padded((1.0,)) == (1.0, 0, 0, 0, 0, 0, 0)
    for bad in (("move", "1"), ("move", "a", "b", "c"), ("move", "0", "0", "0", "up"), ("fly",)):
        with pytest.raises(ValueError):
            command_args(*bad)


def test_the_views_names_are_the_cores_and_the_dialects():
    """The view keeps its own lists (it imports nothing of the core): they must not drift."""
    from payload_ctrl.core.events import ArmState, MagnetState, Refusal
    from payload_ctrl.ground.view import ARM_STATES, MAGNET_STATES, REFUSALS

    assert tuple(r.name for r in Refusal) == REFUSALS
    assert (
        tuple(
            dialect.enums["PAYLOAD_REFUSAL"][r.value].name.removeprefix("PAYLOAD_REFUSAL_")
            for r in Refusal
        )
        == REFUSALS
    )
    assert tuple(a.name for a in sorted(ArmState, key=lambda a: a.value)) == ARM_STATES
    assert tuple(m.name for m in sorted(MagnetState, key=lambda m: m.value)) == MAGNET_STATES
