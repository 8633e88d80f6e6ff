"""Streamed-target refusals in words without a flood (sans-I/O).

A vision node streams targets at 10-30 Hz; while the object is out of reach every one of them is
refused for the same reason. Texting each would spend the STATUSTEXT budget on one fact and
crowd out the texts that matter. The first refusal of a run is said in full; the same reason
again within ``period_s`` is counted, and the count is said with the latest text once the period
is over (from a refusal or from ``due``). A refusal for another reason says what was left and
starts a new run. Every refusal is still counted in the status (``refusal_count``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from payload_ctrl.core.events import Refusal


@dataclass
class TargetRefusalDigest:
    """Texts for streamed-target refusals: the first of a run at once, the rest as one count
    per ``period_s`` (s)."""

    period_s: float = 2.0
    _reason: Refusal | None = None
    _said_s: float = -math.inf
    _unsaid: int = 0
    _latest: str = ""

    def refused(self, now: float, refusal: Refusal, text: str) -> list[str]:
        """The texts to send for a target refused at ``now`` (s) for ``refusal``, ``text``."""
        quiet = now - self._said_s >= self.period_s
        if refusal is self._reason and not (quiet and not self._unsaid):
            self._unsaid += 1
            self._latest = text
            return self.due(now)
        said = self._summary(now)  # the rest of the run before
        self._reason, self._said_s = refusal, now
        return [*said, f"target refused: {text}"]

    def due(self, now: float) -> list[str]:
        """The count of the refusals not said yet, once ``period_s`` has passed since the last
        text (s); nothing otherwise."""
        if self._unsaid and now - self._said_s >= self.period_s:
            return self._summary(now)
        return []

    @property
    def next_due_s(self) -> float:
        """When ``due`` will have something to say (s); ``inf`` when nothing waits."""
        return self._said_s + self.period_s if self._unsaid else math.inf

    def _summary(self, now: float) -> list[str]:
        if not self._unsaid:
            return []
        n, reason = self._unsaid, self._reason
        self._unsaid, self._said_s = 0, now
        name = reason.name if reason is not None else "?"
        times = "time" if n == 1 else "times"
        return [f"target refused {n} more {times} ({name}); latest: {self._latest}"]
