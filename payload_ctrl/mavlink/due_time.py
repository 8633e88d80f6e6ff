"""When the MAVLink component next has periodic work: one value, lowered in one place."""

from __future__ import annotations

import math


class DueTime:
    """The component's next due time (s, monotonic; -inf: due at once).

    Work that falls due earlier (a command to repeat, a text count to send, a stream request)
    lowers it with :meth:`wake_by`; the periodic pass sets it anew with :meth:`reset` from what
    each part has pending.
    """

    __slots__ = ("next_due_s",)

    def __init__(self) -> None:
        self.next_due_s = -math.inf

    def wake_by(self, when_s: float) -> None:
        """Have the periodic work run no later than ``when_s`` (s)."""
        self.next_due_s = min(self.next_due_s, when_s)

    def reset(self, when_s: float) -> None:
        """The periodic pass's new due time (s): the earliest of what is pending."""
        self.next_due_s = when_s
