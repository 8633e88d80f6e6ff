"""Who is in control of the arm: one sender at a time, after the gimbal protocol v2 pattern.

While a sender holds control, motion from anyone else is refused with MAV_RESULT 10
(NOT_IN_CONTROL). Taking control from a holder needs the take-over flag; only the holder can
release; control lapses when the holder has been silent for the timeout.
"""

from __future__ import annotations

import math

from payload_ctrl.core.events import Refusal, Requester
from payload_ctrl.mavlink.commands import CommandVerdict
from payload_ctrl.mavlink.ids import MavResult

TAKE = 1.0
"""PAYLOAD_CONTROL_ACTION_TAKE."""
RELEASE = 2.0
"""PAYLOAD_CONTROL_ACTION_RELEASE."""


class ControlLock:
    """The control holder and the rules for changing it.

    Parameters
    ----------
    timeout_s
        Control lapses when nothing was heard from the holder for this long (s).
    """

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self.holder: Requester | None = None

    def refuses(self, source: Requester) -> bool:
        """Whether motion from ``source`` must be refused (someone else holds control)."""
        return self.holder is not None and self.holder != source

    def busy_text(self) -> str:
        """Who holds control, for a refusal's STATUSTEXT."""
        holder = self.holder
        return "" if holder is None else f"{holder.sysid}/{holder.compid} in control"

    def command(self, source: Requester, action: float, take_over: float) -> CommandVerdict:
        """MAV_CMD_PAYLOAD_CONTROL from ``source``: param 1 ``action``, param 2 ``take_over``."""
        holder = self.holder
        if action == TAKE:
            if self.refuses(source) and take_over != 1.0:
                return CommandVerdict(
                    MavResult.TEMPORARILY_REJECTED, Refusal.NOT_IN_CONTROL, self.busy_text()
                )
            self.holder = source
            return CommandVerdict(
                MavResult.ACCEPTED, text=f"{source.sysid}/{source.compid} in control"
            )
        if action == RELEASE:
            if holder is None:
                return CommandVerdict(MavResult.ACCEPTED)
            if holder != source:
                return CommandVerdict(
                    MavResult.NOT_IN_CONTROL, Refusal.NOT_IN_CONTROL, self.busy_text()
                )
            self.holder = None
            return CommandVerdict(MavResult.ACCEPTED, text="control released")
        if math.isnan(action):
            return CommandVerdict(MavResult.DENIED, Refusal.NOT_FINITE, "action is nan")
        return CommandVerdict(MavResult.DENIED, Refusal.OUT_OF_RANGE, f"action {action:g}")

    def lapse(self, now: float, last_heard_s: float | None) -> Requester | None:
        """Release a holder silent since ``last_heard_s`` for longer than the timeout.

        Returns
        -------
        Requester or None
            The holder that lost control, or None.
        """
        holder = self.holder
        if holder is None or last_heard_s is None or now - last_heard_s <= self.timeout_s:
            return None
        self.holder = None
        return holder
