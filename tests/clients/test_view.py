"""ArmView from real encoded-and-parsed packets, and the user actions' commands."""

import math

import pytest

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.core.events import Requester
from payload_ctrl.ground.view import ArmView, command_args, padded
from payload_ctrl.mavlink.adapter import MavlinkCodec
from payload_ctrl.mavlink.messages import (
    ArmStatusOut,
    CommandAckOut,
    HeartbeatOut,
    NamedValueIntOut,
    StatusTextOut,
)

NAN3 = (math.nan,) * 3
GCS = Requester(255, 190)


def heard(*outs):
    codec = MavlinkCodec(1, 50)
    parser = dialect.MAVLink(None)
    return [parser.parse_buffer(codec.encode(o))[0] for o in outs]


def test_the_view_follows_status_answers_and_texts():
    view = ArmView()
    reason = "MOVE: out of reach: 0.508 m from joint 2, links reach 0.470 m at most"
    msgs = heard(
        HeartbeatOut(48, 8, 3),
        ArmStatusOut(
            1, 2, 2, 8, (0.1, 0.2, 0.3), NAN3, (0.1, 0, 0.2), 0.0, 0, 0, 4, 5, 5, 255, 190, 0
        ),
        CommandAckOut(GCS, 47100, 2, 0, 4),
        StatusTextOut(4, reason[:50], 9, 0),
        StatusTextOut(4, reason[50:], 9, 1),
    )
    lines = [view.absorb(10.0, m) for m in msgs]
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
        HeartbeatOut(48, 8, 3),
        NamedValueIntOut(0, "PC_STATE", 3 | 0 << 8 | 13 << 16),
        NamedValueIntOut(0, "PC_CTRL", 255 << 8 | 190),
    ):
        view.absorb(1.0, m)
    assert (view.arm_state, view.magnet, view.last_refusal) == ("MOVING", "OFF", "BUSY")
    assert view.controller == (255, 190) and view.status_source == "mirror"


def test_messages_from_others_are_not_the_arm():
    view = ArmView()
    codec = MavlinkCodec(1, 1)
    parser = dialect.MAVLink(None)
    (autopilot,) = parser.parse_buffer(codec.encode(HeartbeatOut(2, 3, 4)))
    assert view.absorb(1.0, autopilot) is None and view.target is None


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
