"""Recorded against reproduced decisions, compared as they stream in, in bounded memory.

A decision is what the controller did that matters on the flight: a board command (goals,
speeds, magnet action, park) or the final answer to a command (its COMMAND_ACK result and
refusal). ``StreamDiff`` lines up the recorded and the reproduced sequence of one kind in order;
where they differ it looks a few decisions ahead on both sides for the next agreement, so one
missing command counts once instead of shifting everything after it. Only the decisions not yet
lined up are held (at most ``window`` a side), whatever the flight's length.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Hashable
from dataclasses import dataclass

from payload_ctrl.board.protocol import ArmCommand, Command, MagnetCommand, MagnetOp, ParkCommand
from payload_ctrl.core.events import Refusal
from payload_ctrl.mavlink.ids import COMMAND_NAMES, MavResult

WINDOW = 16
"""Decisions looked ahead on each side for the next agreement."""
TICK_TOLERANCE = 1
"""Servo ticks (0.29 degree) by which an arm command's goals and speeds may differ and still be
the same decision in a recording of format 1: it does not hold the loop's passes, so the replay
wakes at the recorded times, the flight's loop a little after them, and a level-frame goal
follows the predicted attitude: a goal on the edge of a tick can round either way. A format 2
recording replays each pass at its own time: its decisions compare exactly (tolerance 0)."""


@dataclass(frozen=True, slots=True)
class Decision:
    """One decision: when (Unix s), what to compare (``key``) and how to say it (``text``).

    ``resend``: a board command re-sent with the seq of one sent before (the core's re-send of
    an unacknowledged frame); ``seq`` is the board seq (None for answers).
    """

    time_s: float
    key: Hashable
    text: str
    seq: int | None = None
    resend: bool = False


@dataclass(frozen=True, slots=True)
class Divergence:
    """Where the two sequences first disagree at one place.

    ``kind``: ``changed`` (both did something, not the same), ``missing`` (recorded, not
    reproduced) or ``extra`` (reproduced, not recorded).
    """

    stream: str
    index: int
    kind: str
    recorded: Decision | None
    reproduced: Decision | None

    @property
    def time_s(self) -> float:
        """The earlier of the two decisions' times (Unix s)."""
        times = [d.time_s for d in (self.recorded, self.reproduced) if d is not None]
        return min(times)


class StreamDiff:
    """In-order comparison of one kind of decision; ``on_divergence`` hears each difference."""

    def __init__(
        self,
        stream: str,
        on_divergence: Callable[[Divergence], None],
        window: int = WINDOW,
        tolerance: int = TICK_TOLERANCE,
    ) -> None:
        self.stream = stream
        self.tolerance = tolerance
        """Servo ticks arm commands may differ by and be the same decision."""
        self.recorded: deque[Decision] = deque()
        self.reproduced: deque[Decision] = deque()
        self.recorded_count = 0
        self.reproduced_count = 0
        self.matched = 0
        self.divergences = 0
        self._on_divergence = on_divergence
        self._window = window
        self._index = 0  # position in the recorded sequence of recorded[0]

    def add_recorded(self, decision: Decision) -> None:
        self.recorded_count += 1
        self.recorded.append(decision)
        self._settle(final=False)

    def add_reproduced(self, decision: Decision) -> None:
        self.reproduced_count += 1
        self.reproduced.append(decision)
        self._settle(final=False)

    def finish(self) -> None:
        """The flight is over: whatever is left unmatched on either side is a divergence."""
        self._settle(final=True)
        while self.recorded:
            self._diverge("missing", self.recorded.popleft(), None)
        while self.reproduced:
            self._diverge("extra", None, self.reproduced.popleft())

    def _settle(self, *, final: bool) -> None:
        rec, rep = self.recorded, self.reproduced
        while rec and rep:
            if same(rec[0], rep[0], self.tolerance):
                rec.popleft()
                rep.popleft()
                self.matched += 1
                self._index += 1
                continue
            skip = self._next_agreement()
            if skip is None:
                full = len(rec) >= self._window or len(rep) >= self._window
                if not (final or full):
                    return  # what comes next may still line them up
                self._diverge("changed", rec.popleft(), rep.popleft())
                continue
            a, b = skip
            for _ in range(min(a, b)):
                self._diverge("changed", rec.popleft(), rep.popleft())
            for _ in range(a - min(a, b)):
                self._diverge("missing", rec.popleft(), None)
            for _ in range(b - min(a, b)):
                self._diverge("extra", None, rep.popleft())

    def _next_agreement(self) -> tuple[int, int] | None:
        """The fewest decisions (a recorded, b reproduced) to pass over to the next agreement."""
        rec, rep = self.recorded, self.reproduced
        best: tuple[int, int] | None = None
        for a in range(min(len(rec), self._window)):
            for b in range(min(len(rep), self._window)):
                if (a or b) and same(rec[a], rep[b], self.tolerance):
                    if best is None or a + b < sum(best):
                        best = (a, b)
                    break
        return best

    def _diverge(self, kind: str, recorded: Decision | None, reproduced: Decision | None) -> None:
        self.divergences += 1
        self._on_divergence(Divergence(self.stream, self._index, kind, recorded, reproduced))
        if recorded is not None:
            self._index += 1


# ---------------------------------------------------------------- decisions of each kind


def same(a: Decision, b: Decision, tolerance: int = TICK_TOLERANCE) -> bool:
    """Whether two decisions are the same: equal keys, or arm commands whose goals and speeds
    differ by at most ``tolerance`` ticks (magnet action and re-send alike)."""
    if a.key == b.key:
        return True
    ka, kb = a.key, b.key
    if not (isinstance(ka, tuple) and isinstance(kb, tuple) and ka[0] == kb[0] == "arm"):
        return False
    if ka[3:] != kb[3:]:
        return False
    pairs = zip((*ka[1], *ka[2]), (*kb[1], *kb[2]), strict=True)
    return all(abs(x - y) <= tolerance for x, y in pairs)


_MAGNET_NAMES = {int(op): op.name for op in MagnetOp}
"""The board's magnet actions by number (its own numbering, not MOVE param 2's)."""


def board_decision(time_s: float, command: Command, resend: bool) -> Decision:
    """The decision a board command is (a re-send compares as the command it repeats, marked)."""
    again = " (re-sent)" if resend else ""
    if isinstance(command, ArmCommand):
        magnet = _MAGNET_NAMES.get(int(command.magnet), str(int(command.magnet)))
        key: Hashable = (
            "arm",
            command.goal_ticks,
            command.speed_units,
            int(command.magnet),
            resend,
        )
        text = (
            f"ARM_COMMAND seq {command.seq}{again}: goals {list(command.goal_ticks)} ticks, "
            f"speeds {list(command.speed_units)}, magnet {magnet}"
        )
    elif isinstance(command, MagnetCommand):
        action = _MAGNET_NAMES.get(int(command.action), str(int(command.action)))
        key = ("magnet", int(command.action), resend)
        text = f"MAGNET seq {command.seq}{again}: {action}"
    elif isinstance(command, ParkCommand):
        key = ("park", resend)
        text = f"PARK seq {command.seq}{again}"
    else:
        key = ("ping",)
        text = "PING"
    seq = None if not isinstance(command, ArmCommand | MagnetCommand | ParkCommand) else command.seq
    return Decision(time_s, key, text, seq, resend)


def result_text(result: int, refusal: int) -> str:
    """``DENIED (WORK_REGION)``: a MAV_RESULT and the PAYLOAD_REFUSAL that came with it."""
    try:
        name = MavResult(result).name
    except ValueError:
        name = f"result {result}"
    if refusal:
        try:
            return f"{name} ({Refusal(refusal).name})"
        except ValueError:
            return f"{name} (refusal {refusal})"
    return name


def answer_decision(time_s: float, command: int, result: int, refusal: int) -> Decision:
    """The decision a final COMMAND_ACK is."""
    name = COMMAND_NAMES.get(command, str(command))
    return Decision(
        time_s,
        ("ack", command, result, refusal),
        f"{name} ({command}) answered {result_text(result, refusal)}",
    )
