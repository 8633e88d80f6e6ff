"""Streamed-target refusals in words without a flood (sans-I/O).

A vision node streams targets at 10-30 Hz; while the object is out of reach every one of them is
refused for the same reason. Texting each would spend the STATUSTEXT budget on one fact and
crowd out the texts that matter. Each reason keeps its own run: its first refusal is said in
full; the same reason again within ``period_s`` is counted, and the count is said with the latest
text once the period is over (from a refusal or from ``due``). Reasons that alternate (a sender
not in control beside the controller's own stream) are digested each on its own. Every refusal
is still counted in the status (``refusal_count``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from payload_ctrl.core.events import Refusal


@dataclass
class _Run:
    """One reason's refusals: when it was last said (s), and what was not said since."""

    said_s: float = -math.inf
    unsaid: int = 0
    latest: str = ""


@dataclass
class TargetRefusalDigest:
    """Texts for streamed-target refusals: per reason, the first of a run at once, the rest as
    one count per ``period_s`` (s)."""

    period_s: float = 2.0
    _runs: dict[Refusal, _Run] = field(default_factory=dict)

    def refused(self, now: float, refusal: Refusal, text: str) -> list[str]:
        """The texts to send for a target refused at ``now`` (s) for ``refusal``, ``text``."""
        run = self._runs.setdefault(refusal, _Run())
        if not run.unsaid and now - run.said_s >= self.period_s:
            run.said_s = now
            return [f"target refused: {text}"]
        run.unsaid += 1
        run.latest = text
        return self._count(now, refusal, run)

    def due(self, now: float) -> list[str]:
        """The counts of the refusals not said yet whose ``period_s`` has passed since their
        reason was last said (s); nothing otherwise."""
        texts: list[str] = []
        for refusal, run in self._runs.items():
            texts += self._count(now, refusal, run)
        return texts

    @property
    def next_due_s(self) -> float:
        """When ``due`` will have something to say (s); ``inf`` when nothing waits."""
        waiting = [r.said_s + self.period_s for r in self._runs.values() if r.unsaid]
        return min(waiting, default=math.inf)

    def _count(self, now: float, refusal: Refusal, run: _Run) -> list[str]:
        if not run.unsaid or now - run.said_s < self.period_s:
            return []
        n = run.unsaid
        run.unsaid, run.said_s = 0, now
        times = "time" if n == 1 else "times"
        return [f"target refused {n} more {times} ({refusal.name}); latest: {run.latest}"]
