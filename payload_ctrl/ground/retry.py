"""Commands sent again as MAVLink's command protocol says (sans-I/O, times in s passed in).

mavlink.io "Command Protocol": a COMMAND_LONG with no COMMAND_ACK within a timeout is sent again,
the same, with ``confirmation`` + 1. An IN_PROGRESS answer says the arm has it: the wait starts
again and nothing is sent while answers come; a final answer ends it. The arm answers a retry as
the original command and never runs it twice (payload_ctrl/mavlink/component.py), so a retry is
safe. :class:`CommandRetry` keeps the commands in flight for both the teleop UI and the MAVProxy
module; they send what :meth:`CommandRetry.send` and :meth:`CommandRetry.due` return and hand it
the arm's answers.

- A command is sent at most :data:`TRIES` times in a row without an answer, :data:`ACK_TIMEOUT_S`
  apart (an IN_PROGRESS answer counts as the first of them); then it is given up (a
  :class:`Lapse`), and the sender is free to send again: at most ``TRIES * ACK_TIMEOUT_S`` after
  the last word from the arm.
- STOP is sent again every :data:`STOP_RESEND_S` until it is answered, however long that takes;
  after :data:`TRIES` unanswered sends its failure is reported once.
- Each goes to the arm it was first sent to (the send carries its target).
- One motion command per arm in flight: sending MOVE, HOLD, PARK or STOP ends the retries of the
  other one still unanswered (a MOVE sent again after a STOP would start the arm again).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from payload_ctrl.ground.view import COMMAND_NAMES, Address, Params, padded
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_HOLD as HOLD
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_MOVE as MOVE
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_PARK as PARK
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_STOP as STOP
from payload_ctrl.mavlink.ids import MavResult

ACK_TIMEOUT_S = 1.0
"""Wait for an answer (s) before a command is sent again: twice the arm's IN_PROGRESS period."""
STOP_RESEND_S = 0.5
"""STOP's wait (s): it is sent again at 2 Hz until answered."""
TRIES = 3
"""Sends in a row without an answer before a command is given up (STOP: reported)."""
CONFIRMATION_MAX = 255
"""COMMAND_LONG ``confirmation`` is a uint8: it stays at 255 from then on."""
MOTION = frozenset({MOVE, HOLD, PARK, STOP})
"""Commands that move (or stop) the arm: one per arm in flight."""


@dataclass(frozen=True, slots=True)
class Send:
    """A COMMAND_LONG to send now."""

    target: Address
    command: int
    params: Params
    confirmation: int


@dataclass(frozen=True, slots=True)
class Lapse:
    """A command with no answer after ``sends`` sends: given up, or (STOP) still being sent."""

    target: Address
    command: int
    sends: int
    given_up: bool

    def __str__(self) -> str:
        name = COMMAND_NAMES.get(self.command, str(self.command))
        then = "timed out" if self.given_up else "still sending"
        return f"{name}: NO ANSWER after {self.sends} sends, {then}"


@dataclass(slots=True)
class _InFlight:
    send: Send
    due_s: float
    unanswered: int
    """Sends since the last answer (an IN_PROGRESS answer counts as the first send)."""
    sends: int
    told: bool = False


class CommandRetry:
    """The commands in flight, each until its final answer or until it is given up."""

    def __init__(self, timeout_s: float = ACK_TIMEOUT_S, tries: int = TRIES) -> None:
        if not (math.isfinite(timeout_s) and timeout_s > 0.0) or tries < 1:
            raise ValueError(f"timeout {timeout_s} s and {tries} tries: both must be positive")
        self.timeout_s = timeout_s
        self.tries = tries
        self._flying: dict[tuple[Address, int], _InFlight] = {}

    def _wait_s(self, command: int) -> float:
        return min(self.timeout_s, STOP_RESEND_S) if command == STOP else self.timeout_s

    def send(self, now: float, target: Address, command: int, params: tuple[float, ...]) -> Send:
        """A new command (confirmation 0); it replaces the one of its number in flight."""
        if command in MOTION:
            for key in [k for k in self._flying if k[0] == target and k[1] in MOTION]:
                del self._flying[key]
        first = Send(target, command, padded(params), 0)
        self._flying[(target, command)] = _InFlight(first, now + self._wait_s(command), 1, 1)
        return first

    def answered(self, now: float, source: Address, command: int, result: int) -> bool:
        """The arm's answer to us; True when it ended a command in flight (a final one)."""
        flying = self._flying.get((source, command))
        if flying is None:
            return False
        if result == MavResult.IN_PROGRESS:  # the arm has it: wait as after a first send
            flying.unanswered = 1
            flying.due_s = now + self._wait_s(command)
            return False
        del self._flying[(source, command)]
        return True

    def due(self, now: float) -> tuple[list[Send], list[Lapse]]:
        """What to send again now, and the commands that ran out of tries."""
        sends: list[Send] = []
        lapses: list[Lapse] = []
        for key, flying in list(self._flying.items()):
            if now < flying.due_s:
                continue
            command = key[1]
            if flying.unanswered >= self.tries:
                if command != STOP:
                    del self._flying[key]
                    lapses.append(Lapse(key[0], command, flying.sends, given_up=True))
                    continue
                if not flying.told:
                    flying.told = True
                    lapses.append(Lapse(key[0], command, flying.sends, given_up=False))
            again = flying.send.confirmation + 1
            flying.send = replace(flying.send, confirmation=min(again, CONFIRMATION_MAX))
            flying.unanswered += 1
            flying.sends += 1
            flying.due_s = now + self._wait_s(command)
            sends.append(flying.send)
        return sends, lapses

    def in_flight(self, command: int | None = None) -> list[Send]:
        """The commands waiting for an answer (of one number, or all), as last sent."""
        return [f.send for k, f in self._flying.items() if command is None or k[1] == command]

    def forget(self, target: Address) -> list[Send]:
        """Stop sending anything to ``target`` (another arm is chosen); what was in flight."""
        gone = [k for k in self._flying if k[0] == target]
        return [self._flying.pop(k).send for k in gone]

    @property
    def next_due_s(self) -> float:
        """When :meth:`due` next has something to do (inf: nothing in flight)."""
        return min((f.due_s for f in self._flying.values()), default=math.inf)
