"""The request phases' transition table: the core changes phase only as it says, and
docs/controller.md holds the table as ``python -m payload_ctrl.core.phases --markdown``
prints it."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from payload_ctrl.core.phases import TRANSITIONS, Cue, Phase, PhaseError, markdown, next_phase

DOC = Path(__file__).resolve().parents[2] / "docs" / "controller.md"


def test_the_doc_holds_the_transition_table_as_generated():
    text = DOC.read_text(encoding="utf-8")
    found = re.search(r"<!-- phases:begin -->\n(.*?)<!-- phases:end -->", text, re.S)
    assert found is not None, "docs/controller.md has no phases markers"
    assert found.group(1) == markdown(), (
        "docs/controller.md's phase table is not the transition table: paste"
        " `python -m payload_ctrl.core.phases --markdown` between its markers"
    )


def test_the_module_prints_the_table():
    printed = subprocess.run(
        [sys.executable, "-m", "payload_ctrl.core.phases", "--markdown"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert printed == markdown()


def test_every_phase_is_in_the_table_and_every_running_phase_can_fail_back_to_idle():
    assert set(TRANSITIONS) == set(Phase)
    for phase in Phase:
        if phase is not Phase.IDLE:
            assert next_phase(phase, Cue.FAILED) is Phase.IDLE


def test_a_change_the_table_does_not_hold_raises():
    with pytest.raises(PhaseError, match="no transition from IDLE on ARRIVED"):
        next_phase(Phase.IDLE, Cue.ARRIVED)
    with pytest.raises(PhaseError):
        next_phase(Phase.MAGNET, Cue.MOVE_ACCEPTED)
