"""What a replay tells: its listeners as it runs, its result at the end (counts, notes, the
first difference explained). Times are seconds since the replay's first pass unless said."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from mypy_extensions import mypyc_attr

from payload_ctrl.app.divergence import Decision, Divergence
from payload_ctrl.app.process import PayloadProcess
from payload_ctrl.core.events import InputEvent, OutputEvent

_SEEN = (
    ("runs", "run"),
    ("cut_short", "cut short"),
    ("stalls", "stall"),
    ("wall_steps", "wall clock step"),
    ("arm_claims", "arm claimant"),
    ("format_1_runs", "format 1 run"),
)
"""``ReplayResult.seen``'s counts as people say them (one of each; one run is not news)."""


def seen_text(seen: dict[str, int]) -> str:
    """``2 runs, 1 cut short, 3 stalls``: what ``seen`` counts, the nonzero ones ("" for one
    plain run)."""
    return ", ".join(
        f"{n} {name}{'s' if n > 1 and not name.endswith('short') else ''}"
        for key, name in _SEEN
        if (n := seen.get(key, 0)) > (1 if key == "runs" else 0)
    )


@mypyc_attr(allow_interpreted_subclasses=True)  # the review and the tests subclass it
class ReplayListener:
    """Hears the replay as it runs (the review collects its series here); all no-ops."""

    def core_step(self, now: float, event: InputEvent, outputs: list[OutputEvent]) -> None:
        """The core took ``event`` at ``now`` (s) and gave ``outputs``."""

    def tick(self, now: float, process: PayloadProcess) -> None:
        """One pass of the loop has run at ``now`` (s)."""

    def board_command(self, side: str, decision: Decision) -> None:
        """A board command, ``side`` "recorded" or "reproduced"."""

    def answer(self, side: str, decision: Decision, result: int, refusal: int) -> None:
        """A final COMMAND_ACK (MAV_RESULT ``result``, PAYLOAD_REFUSAL ``refusal``)."""

    def divergence(self, divergence: Divergence, explanation: dict[str, Any]) -> None:
        """Recorded and reproduced differ here (``explanation``: as in the summary)."""


@dataclass
class ReplayResult:
    """What the replay did next to what was recorded (counts; times in s since the start)."""

    start_unix_s: float
    duration_s: float
    mavlink_inputs: int
    own_packets: int
    own_ids: list[tuple[int, int]]
    board_reports: int
    board: dict[str, int]
    answers: dict[str, int]
    divergences: int
    first_divergence: dict[str, Any] | None
    emulated_board: bool
    """Every run was replayed on the emulated board (nothing compared)."""
    notes: list[str]
    mavlink_sent: int
    board_drops: dict[str, int]
    mavlink_drops: dict[str, int]
    internal_errors: int
    start_s: float = math.nan
    """The first pass's time on the recording process's clock (s): what ``time_s`` values and
    the listeners' times are counted from."""
    runs: list[dict[str, Any]] = field(default_factory=list)
    """Each run of the recorded process (``summary``)."""
    seen: dict[str, int] = field(default_factory=dict)
    """How many runs, format 1 runs, runs cut short, stalls, wall clock steps and claimants to
    the arm's ids the recording held."""

    @property
    def same(self) -> bool:
        """Whether the reproduced decisions are the recorded ones (always, with an emulated
        board: there is nothing recorded to differ from)."""
        return self.divergences == 0

    def summary(self) -> dict[str, Any]:
        """Everything, as JSON-ready values."""
        return {
            "same": self.same,
            "divergences": self.divergences,
            "first_divergence": self.first_divergence,
            "duration_s": round(self.duration_s, 3),
            "start_unix_s": self.start_unix_s,
            "mavlink_inputs": self.mavlink_inputs,
            "own_packets": self.own_packets,
            "own_ids": [list(i) for i in self.own_ids],
            "board_reports": self.board_reports,
            "board_commands": self.board,
            "command_answers": self.answers,
            "emulated_board": self.emulated_board,
            "mavlink_sent": self.mavlink_sent,
            "board_drops": self.board_drops,
            "mavlink_drops": self.mavlink_drops,
            "internal_errors": self.internal_errors,
            "runs": self.runs,
            "seen": self.seen,
            "notes": self.notes,
        }
