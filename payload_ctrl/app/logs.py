"""Logging set-up: text lines for people, or JSON lines for log collectors."""

from __future__ import annotations

import json
import logging
import math
import sys


class JsonLines(logging.Formatter):
    """One JSON object a record: time (Unix s), level, logger, message."""

    def format(self, record: logging.LogRecord) -> str:
        return json.dumps(
            {
                "t": round(record.created, 6),
                "level": record.levelname.lower(),
                "logger": record.name,
                "msg": record.getMessage(),
            }
        )


def setup_logging(level: str, json_lines: bool) -> None:
    """Log to standard error at ``level`` (debug, info, warning, error)."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(
        JsonLines() if json_lines else logging.Formatter("%(asctime)s %(levelname)-7s %(message)s")
    )
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level.upper())


class GrowthThrottle:
    """Says when counters changed since they were last reported, at most once a period.

    Parameters
    ----------
    period_s
        Shortest time between two reports (s); a report at ``now = inf`` is never held back.
    """

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self._reported: tuple[int, ...] | None = None
        self._next_s = -math.inf

    def due(self, now: float, counts: tuple[int, ...]) -> bool:
        """Whether ``counts`` should be reported at ``now`` (then they count as reported).

        Counts that were never reported are compared with all zeros: nothing to say at start.
        """
        reported = self._reported if self._reported is not None else (0,) * len(counts)
        if counts == reported or now < self._next_s:
            return False
        self._reported = counts
        self._next_s = now + self.period_s
        return True
