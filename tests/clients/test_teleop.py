"""``payload-ctrl teleop`` on a real pseudo-terminal against the real process: keys in, the
screen (through a terminal emulator) out; directly and over the lossy relay."""

import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from payload_ctrl.ground.teleop import TeleopModel
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_MOVE as MOVE
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_STOP as STOP
from tests.clients.pty_terminal import PtyTerminal
from tests.clients.system import ArmSystem, arm_system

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


def test_the_model_waits_with_the_newest_jog_while_a_move_runs():
    model = TeleopModel()
    assert model.key("w") == [] and "unknown" in model.note  # no position yet
    model.view.end_effector_m = (0.1, 0.0, 0.2)
    (first,) = model.key("w")
    assert first == (MOVE, (12.0, 0.0, 0.0, 0.0, 0.11, 0.0, 0.2))
    assert model.key("d") == [] and model.key("e") == []  # waiting: the newest only
    (second,) = model.answered(MOVE, 0)
    assert second[1][4:] == (0.11, 0.01, 0.19)
    model.key("w")
    assert model.key(" ") == [(STOP, ())] and model.waiting is None
    model.key("f")
    assert model.frame == "level" and model.target is None
    for _ in range(20):
        model.key("+")
    assert model.step_m == 0.1
