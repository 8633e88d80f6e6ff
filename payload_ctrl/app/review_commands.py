"""Each command of a log with its answer: COMMAND_LONG / COMMAND_INT matched to COMMAND_ACK.

The MAVLink command protocol (https://mavlink.io/en/services/command.html): the receiver answers
a command with COMMAND_ACK carrying the same ``command``, addressed back to the sender
(``target_system`` / ``target_component``; 0 in older senders: anyone); IN_PROGRESS acks may
come first (``progress``), then one final answer. A sender re-sends an unanswered command with
``confirmation`` counted up. So an ack answers the oldest unanswered command of its ``command``
id that its sender was addressed by (target 0 is broadcast) and that came from the ack's
target; a command with ``confirmation`` > 0 while one of the same id from the same sender to
the same target waits is that one re-sent. What no ack answers stays "no answer".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.divergence import result_text
from payload_ctrl.mavlink.ids import MavResult

Ids = tuple[int, int]


def enum_name(enum: str, value: int) -> str:
    """``value``'s name in the dialect's enum ``enum`` (``MAV_AUTOPILOT_PX4``), or the number."""
    entry = dialect.enums.get(enum, {}).get(value)
    return str(entry.name) if entry is not None else str(value)


@dataclass
class CommandRow:
    """One command and what became of it (times in s since the flight's start)."""

    time_s: float
    sender: Ids
    target: Ids
    command: int
    params: tuple[float, ...]
    sends: int = 1
    progress: int | None = None
    """The latest IN_PROGRESS ack's progress (%); None when none came."""
    answer_s: float | None = None
    result: int | None = None
    result_param2: int = 0
    answered_by: Ids | None = None
    by_arm: bool = False
    """The answer is the arm's (its ``result_param2`` is a PAYLOAD_REFUSAL)."""

    @property
    def name(self) -> str:
        """``MAV_CMD_DO_GRIPPER``: the dialect's name of the command, or its number."""
        return enum_name("MAV_CMD", self.command)

    @property
    def answer(self) -> str:
        """``ACCEPTED``, ``DENIED (WORK_REGION)`` (the arm's refusal reason), ``no answer``."""
        if self.result is None:
            pending = "no answer"
            return pending if self.progress is None else f"{pending} (IN_PROGRESS {self.progress}%)"
        return result_text(self.result, self.result_param2 if self.by_arm else 0)


def _addressed(target: Ids, ids: Ids) -> bool:
    """Whether a command for ``target`` reaches ``ids`` (0: every system / component)."""
    return target[0] in (0, ids[0]) and target[1] in (0, ids[1])


@dataclass
class CommandLedger:
    """The commands of one log, in order, each with its answer once one comes."""

    arm_ids: frozenset[Ids] = frozenset()
    rows: list[CommandRow] = field(default_factory=list)
    _open: list[CommandRow] = field(default_factory=list)

    def command(self, t: float, sender: Ids, msg: Any) -> None:
        """A COMMAND_LONG or COMMAND_INT from ``sender`` at ``t``."""
        target = (msg.target_system, msg.target_component)
        again = getattr(msg, "confirmation", 0) > 0
        if again:
            for row in self._open:
                if (row.sender, row.target, row.command) == (sender, target, msg.command):
                    row.sends += 1
                    return
        if msg.get_type() == "COMMAND_INT":
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
        else:
            params = tuple(getattr(msg, f"param{i}") for i in range(1, 8))
        row = CommandRow(t, sender, target, msg.command, params)
        self.rows.append(row)
        self._open.append(row)

    def ack(self, t: float, sender: Ids, msg: Any) -> None:
        """A COMMAND_ACK from ``sender`` at ``t``; an ack no command waits for is ignored."""
        to = (getattr(msg, "target_system", 0), getattr(msg, "target_component", 0))
        for row in self._open:
            if (
                row.command == msg.command
                and _addressed(row.target, sender)
                and (to == (0, 0) or _addressed(to, row.sender))
            ):
                break
        else:
            return
        if msg.result == MavResult.IN_PROGRESS:
            row.progress = getattr(msg, "progress", 0)
            return
        self._open.remove(row)
        row.answer_s, row.result, row.answered_by = t, msg.result, sender
        row.result_param2 = getattr(msg, "result_param2", 0)
        row.by_arm = sender in self.arm_ids

    def finish(self) -> None:
        """The log ended: what is still open has no answer."""
        self._open.clear()
