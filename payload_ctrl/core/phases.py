"""A running request's phases and the transitions between them, as data.

The request runner (``payload_ctrl.core.requests``) changes phase only through
:func:`next_phase`, which looks the change up in ``TRANSITIONS``: a change the table does not
hold is a bug in the core and raises. ``python -m payload_ctrl.core.phases --markdown`` prints
the table for docs/controller.md (a test checks the doc holds it).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from enum import Enum

from mypy_extensions import mypyc_attr


class Phase(Enum):
    """Where the request runner is."""

    IDLE = "idle"
    """No request running."""
    MOVING = "moving"
    """A move or park: the arm goes through its waypoints."""
    ON_TARGET = "on target"
    """A grab during an intercept: waiting for a goal on the target itself before magnetising."""
    MAGNET = "magnet"
    """The magnet action is sent: waiting for the board to report the magnet as asked."""
    CONTACT = "contact"
    """A grab during an intercept, the magnet ON: the arm holds it on the target until its own
    estimate puts the magnet on the object, or the grab's wait ends."""


class Cue(Enum):
    """What moves a request from one phase to the next."""

    MOVE_ACCEPTED = "a move or park accepted (its first waypoint sent)"
    MAGNET_ACCEPTED = "a magnet request accepted (its action sent)"
    GRAB_IN_INTERCEPT = "a grab accepted during an intercept"
    GRAB_AGAIN = "a grab accepted during an intercept, the magnet on from a missed one"
    ARRIVED = "the last waypoint reached, no magnet action"
    ARRIVED_FOR_MAGNET = "the last waypoint reached (its magnet action sent)"
    ON_TARGET = "the intercept's goal on the tracked target itself"
    MAGNET_AS_ASKED = "the board reports the magnet ON (grab) or OFF (release)"
    MAGNET_ON_FOR_CONTACT = "the board reports the magnet ON for a grab in an intercept"
    ON_THE_OBJECT = "the arm's estimate puts the magnet on the object"
    MISSED = "the grab's wait ended with the magnet never on the object"
    FAILED = "timeout, board refusal, loss, reboot or fault, a stop, a newer request"


TRANSITIONS: dict[Phase, dict[Cue, Phase]] = {
    Phase.IDLE: {
        Cue.MOVE_ACCEPTED: Phase.MOVING,
        Cue.MAGNET_ACCEPTED: Phase.MAGNET,
        Cue.GRAB_IN_INTERCEPT: Phase.ON_TARGET,
        Cue.GRAB_AGAIN: Phase.CONTACT,
    },
    Phase.MOVING: {
        Cue.ARRIVED: Phase.IDLE,
        Cue.ARRIVED_FOR_MAGNET: Phase.MAGNET,
        Cue.FAILED: Phase.IDLE,
    },
    Phase.ON_TARGET: {
        Cue.ON_TARGET: Phase.MAGNET,
        Cue.FAILED: Phase.IDLE,
    },
    Phase.MAGNET: {
        Cue.MAGNET_AS_ASKED: Phase.IDLE,
        Cue.MAGNET_ON_FOR_CONTACT: Phase.CONTACT,
        Cue.FAILED: Phase.IDLE,
    },
    Phase.CONTACT: {
        Cue.ON_THE_OBJECT: Phase.IDLE,
        Cue.MISSED: Phase.IDLE,
        Cue.FAILED: Phase.IDLE,
    },
}
"""For each phase, the cues it takes and the phase each leads to."""

REPORTED: dict[Cue, str] = {
    Cue.MOVE_ACCEPTED: "IN_PROGRESS",
    Cue.MAGNET_ACCEPTED: "IN_PROGRESS",
    Cue.GRAB_IN_INTERCEPT: "IN_PROGRESS",
    Cue.GRAB_AGAIN: "IN_PROGRESS",
    Cue.ARRIVED: "DONE",
    Cue.ARRIVED_FOR_MAGNET: "",
    Cue.ON_TARGET: "",
    Cue.MAGNET_AS_ASKED: "DONE",
    Cue.MAGNET_ON_FOR_CONTACT: "",
    Cue.ON_THE_OBJECT: "DONE",
    Cue.MISSED: "FAILED (MISSED)",
    Cue.FAILED: "FAILED",
}
"""The ``RequestUpdate`` state each cue reports ("": none, the request goes on)."""


@mypyc_attr(native_class=False)  # mypyc compiles no subclass of RuntimeError natively
class PhaseError(RuntimeError):
    """A phase change the transition table does not hold (a bug in the core)."""


def next_phase(phase: Phase, cue: Cue) -> Phase:
    """The phase ``cue`` leads to from ``phase``; raises :class:`PhaseError` if none."""
    try:
        return TRANSITIONS[phase][cue]
    except KeyError:
        raise PhaseError(f"no transition from {phase.name} on {cue.name}") from None


def markdown() -> str:
    """The transition table as a Markdown table (one row per transition)."""
    rows = ["| phase | on | next | reported |", "|---|---|---|---|"]
    for phase, moves in TRANSITIONS.items():
        for cue, target in moves.items():
            reported = REPORTED[cue] or "-"
            rows.append(f"| {phase.name} | {cue.value} | {target.name} | {reported} |")
    return "\n".join(rows) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(allow_abbrev=False, prog="python -m payload_ctrl.core.phases")
    parser.add_argument("--markdown", action="store_true", help="print the transition table")
    args = parser.parse_args(argv)
    if args.markdown:
        print(markdown(), end="")
    else:
        parser.print_help()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
