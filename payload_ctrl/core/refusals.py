"""What the core's parts share about refusals: the internal error that carries one, and the
counts the status reports."""

from __future__ import annotations

from dataclasses import dataclass, field

from payload_ctrl.core.events import Refusal


class RefusedError(Exception):
    """Internal: a request or target cannot be served; carries the refusal and a reason."""

    def __init__(self, refusal: Refusal, text: str) -> None:
        super().__init__(text)
        self.refusal = refusal
        self.text = text


@dataclass(slots=True)
class Counters:
    """Counts for the status: refusals by code, board refusals, servo error onsets, re-sends."""

    refusals: dict[Refusal, int] = field(default_factory=lambda: dict.fromkeys(Refusal, 0))
    board_refusals: int = 0
    servo_error_onsets: int = 0
    resent: int = 0
