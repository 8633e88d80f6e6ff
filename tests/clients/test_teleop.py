"""``payload-ctrl teleop`` on a real pseudo-terminal against the real process: keys in, the
screen (through a terminal emulator) out; directly and over the lossy relay."""

import math
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from payload_ctrl.core.events import Requester
from payload_ctrl.ground.retry import Send
from payload_ctrl.ground.teleop import TeleopModel
from payload_ctrl.ground.view import ArmView
from payload_ctrl.kinematics.frames import level_to_body
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_MOVE as MOVE
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_STOP as STOP
from payload_ctrl.mavlink.messages import CommandAckOut
from tests.clients.pty_terminal import PtyTerminal
from tests.clients.system import ArmSystem, arm_system
from tests.clients.test_view import ARM_BEAT, heard, status

TELEOP = (255, 191)

TOPOLOGIES: dict[str, dict[str, Any]] = {"direct": {}, "lossy": {"loss": 0.1, "seed": 7}}


@pytest.fixture(params=list(TOPOLOGIES))
def teleop(request: Any, tmp_path: Path) -> Iterator[tuple[PtyTerminal, ArmSystem]]:
    with arm_system(tmp_path, **TOPOLOGIES[request.param]) as arm:
        term = PtyTerminal(
            [sys.executable, "-m", "payload_ctrl.cli", "teleop", "--mavlink", arm.pymavlink_url]
        )
        try:
            yield term, arm
        finally:
            term.close()


def press_until(term: PtyTerminal, key: str, text: str, tries: int = 3) -> str:
    """Press ``key`` until ``text`` shows (over a lossy link a command may be lost)."""
    for _ in range(tries - 1):
        try:
            return term.wait_for(text, timeout_s=4.0)
        except AssertionError:
            term.press(key)
    return term.wait_for(text, timeout_s=4.0)


@pytest.mark.slow
def test_teleop_jogs_grabs_stops_and_shows_refusals(teleop):
    term, _arm = teleop
    term.wait_for("arm PARKED", timeout_s=20)
    assert "link ok" in term.wait_for("control nobody")
    term.press("c")
    press_until(term, "c", "control 255/191")
    term.press("w")  # 1 cm forward from where the arm is
    press_until(term, "w", "move: ACCEPTED")
    term.press("g")
    press_until(term, "g", "magnet ON", tries=4)
    term.press("++++")  # 1 cm -> 10 cm steps (the largest)
    screen = term.wait_for("step 100 mm")
    term.press("w")  # out of reach within a few steps
    screen = press_until(term, "w", "OUT_OF_REACH", tries=5)
    assert "out of reach" in term.wait_for("last refusal OUT_OF_REACH: MOVE: out of reach")
    term.press(" ")  # STOP, one key
    press_until(term, " ", "stop: ACCEPTED")
    term.press("r")
    press_until(term, "r", "magnet OFF", tries=4)
    term.press("p")
    press_until(term, "p", "arm PARKED", tries=4)
    assert "teleop" in screen
    term.press("Q")
    assert term.close() == 0


def model_with_arm(ee=(0.1, 0.0, 0.2), roll=math.nan, pitch=math.nan) -> TeleopModel:
    """A model that heard the arm at 1/50 and its status (teleop's own address 255/191)."""
    model = TeleopModel(ArmView(own=TELEOP))
    for m in heard(ARM_BEAT, status(ee=ee, roll=roll, pitch=pitch)):
        model.absorb(0.0, m)
    return model


def ack(command, result, to=TELEOP):
    (msg,) = heard(CommandAckOut(Requester(*to), command, result))
    return msg


def test_the_model_waits_with_the_newest_jog_while_a_move_runs():
    model = TeleopModel()
    assert model.key(0.0, "w") == [] and "unknown" in model.note  # no position yet
    model = model_with_arm()
    (first,) = model.key(0.0, "w")
    assert first == Send((1, 50), MOVE, (12.0, 0.0, 0.0, 0.0, 0.11, 0.0, 0.2), 0)
    assert model.key(0.1, "d") == [] and model.key(0.1, "e") == []  # waiting: the newest only
    assert model.absorb(0.2, ack(MOVE, 5)) == []  # IN_PROGRESS
    (second,) = model.absorb(0.3, ack(MOVE, 0))
    assert second.params[4:] == (0.11, 0.01, 0.19) and second.confirmation == 0
    model.key(0.4, "w")
    (stop,) = model.key(0.5, " ")
    assert stop.command == STOP and model.waiting is None and not model.moving
    model.key(0.6, "f")
    assert model.frame == "level" and model.target is None
    for _ in range(20):
        model.key(0.7, "+")
    assert model.step_m == 0.1


def test_a_lost_move_is_sent_again_and_one_never_answered_frees_the_jogs():
    model = model_with_arm()
    (first,) = model.key(0.0, "w")
    model.key(0.1, "w")  # waits
    again = [s for t in range(1, 400) for s in model.tick(t * 0.01)]
    assert [s.confirmation for s in again] == [1, 2] and {s.params for s in again} == {first.params}
    assert model.tick(3.0) == [] and "move: NO ANSWER after 3 sends, timed out" in model.note
    assert "timed out" in model.screen(3.0) and not model.moving
    (jog,) = model.key(3.1, "w")  # free to jog again, from the measured point
    assert jog.params[4] == 0.11 and jog.confirmation == 0


def test_stop_is_sent_until_answered_and_shown():
    model = model_with_arm()
    model.key(0.0, " ")
    sends = [s for t in range(1, 300) for s in model.tick(t * 0.01)]
    assert [s.command for s in sends] == [STOP] * 5 and sends[-1].confirmation == 5
    assert "stop: NO ANSWER after 3 sends, still sending" in model.screen(3.0)
    model.absorb(3.0, ack(STOP, 0))
    assert "stop: ACCEPTED" in model.screen(3.0) and model.tick(10.0) == []


def test_an_answer_to_another_station_does_not_end_our_move():
    model = model_with_arm()
    model.key(0.0, "w")
    model.key(0.1, "w")  # waits for the first to end
    assert model.absorb(0.2, ack(MOVE, 0, to=(255, 190))) == []  # another station's
    assert model.moving and model.waiting is not None and MOVE not in model.view.answers
    (second,) = model.absorb(0.3, ack(MOVE, 0))
    assert second.params[4] == 0.12


def test_a_level_jog_starts_from_the_measured_point_turned_into_the_level_frame():
    roll = math.radians(15)
    model = model_with_arm(ee=(0.1, 0.0, 0.2), roll=roll, pitch=0.0)
    model.key(0.0, "f")
    (jog,) = model.key(0.0, "w")
    assert jog.params[0] == 20.0  # the level frame
    moved_to = level_to_body(jog.params[4:], roll, 0.0)  # as the arm turns it back
    step = [m - e for m, e in zip(moved_to, (0.1, 0.0, 0.2), strict=True)]
    assert math.dist(moved_to, (0.1, 0.0, 0.2)) == pytest.approx(0.01, abs=2e-4)
    assert step[0] == pytest.approx(0.01, abs=2e-4)  # forward is forward at any roll


def test_no_level_jog_without_the_arms_attitude():
    model = model_with_arm()  # the status has no attitude (NaN)
    model.key(0.0, "f")
    assert model.key(0.0, "w") == [] and "attitude unknown" in model.note
    assert model.target is None
