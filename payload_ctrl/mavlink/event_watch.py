"""Which happenings the component sees become events (sans-I/O): a pilot's view of the arm.

The component sees the core's status snapshots, its texts and refusals, and who holds control;
:class:`EventWatch` turns the changes that matter into numbered events of an
:class:`~payload_ctrl.mavlink.events.EventLog`:

- the magnet's state (the board's report: ON, and OFF after it was on), a grab missed (the
  status's GRAB_MISSED bit set), from the snapshots;
- board faults, from the core's ERROR texts ``board fault: WHY`` (the core says each new fault
  once): a servo id mismatch and a servo of another model (the wording of
  :func:`payload_ctrl.core.identity.identity_fault`, which tests/mavlink/test_events.py holds it
  to) are events of their own, with their numbers; every other one a ``board_fault``, sent
  with the next snapshot (the status that shows it), naming the servo: the one the reason
  names, the first with an error code, or the one silent joint (0: the board, or several);
  ``board status lost`` (CRITICAL) a ``board_lost``;
- a request or streamed target refused for the work region (targets: once a run, as the
  STATUSTEXT digest says a run of refusals once);
- control taken, released, or lapsed.
"""

from __future__ import annotations

import math
import re

from payload_ctrl.core.events import MagnetState, Refusal, Requester, Severity, StatusText
from payload_ctrl.mavlink.events import EventKind, EventLog
from payload_ctrl.mavlink.messages import EventOut
from payload_ctrl.mavlink.status import ArmStatusSnapshot, PayloadStatusFlags

_FAULT_PREFIX = "board fault: "
_LOST_PREFIX = "board status lost"
_SWAPPED = re.compile(
    r"the board drives servo ids \[(\d+), (\d+), (\d+)\], the configuration has"
    r" \[(\d+), (\d+), (\d+)\]"
)
_MODEL = re.compile(r"servo (\d) is model (\d+), not an AX-12A")
_SERVO = re.compile(r"\bservo (\d)\b")
_SERVO_ERRORS = re.compile(r"servo errors \[(\d+), (\d+), (\d+)\]")
TARGET_REFUSAL_GAP_S = 2.0
"""Streamed targets refused for the region: one event, then none until they stop this long."""


class EventWatch:
    """The component's events: feed it what the component sees, send what it returns."""

    def __init__(self, log: EventLog | None = None) -> None:
        self.log = log or EventLog()
        self._snapshot = ArmStatusSnapshot()
        self._last_target_refusal_s = -math.inf
        self._pending_fault: int | None = None
        """The servo a board fault said but not yet sent names (0: none named)."""

    def on_text(self, time_boot_ms: int, text: StatusText) -> list[EventOut]:
        """A text of the core's: board faults and a lost board are events."""
        said = text.text
        if text.severity <= Severity.CRITICAL and said.startswith(_LOST_PREFIX):
            return [self.log.emit(time_boot_ms, EventKind.BOARD_LOST)]
        if text.severity > Severity.ERROR or not said.startswith(_FAULT_PREFIX):
            return []
        why = said[len(_FAULT_PREFIX) :]
        swapped = _SWAPPED.search(why)
        if swapped:
            ids = tuple(int(g) for g in swapped.groups())
            return [self.log.emit(time_boot_ms, EventKind.SERVO_SWAPPED, *ids)]
        model = _MODEL.search(why)
        if model:
            servo, number = int(model.group(1)), int(model.group(2))
            return [self.log.emit(time_boot_ms, EventKind.WRONG_SERVO_MODEL, servo, number)]
        named, errors = _SERVO.search(why), _SERVO_ERRORS.search(why)
        if errors:
            codes = [int(g) for g in errors.groups()]
            self._pending_fault = next(k for k, e in enumerate(codes, 1) if e) if any(codes) else 0
        else:
            self._pending_fault = int(named.group(1)) if named else 0
        return []  # sent with the next snapshot, which shows the fault (a silent servo's NaN)

    def on_snapshot(self, time_boot_ms: int, snapshot: ArmStatusSnapshot) -> list[EventOut]:
        """A new status of the core's: a board fault said since the last (its servo: the one
        the text named, else the one silent servo), the magnet's changes, a grab missed."""
        before, self._snapshot = self._snapshot, snapshot
        out = []
        if self._pending_fault is not None:
            servo, self._pending_fault = self._pending_fault, None
            if not servo:
                silent = [k for k, q in enumerate(snapshot.joints_rad, 1) if not math.isfinite(q)]
                servo = silent[0] if len(silent) == 1 else 0
            kind, errors = EventKind.BOARD_FAULT, snapshot.error_count
            out.append(self.log.emit(time_boot_ms, kind, servo, errors))
        magnet, was = snapshot.magnet, before.magnet
        if magnet is MagnetState.ON and was is not MagnetState.ON:
            out.append(self.log.emit(time_boot_ms, EventKind.MAGNET_ON))
        elif magnet is MagnetState.OFF and was in (MagnetState.ON, MagnetState.DEMAGNETISING):
            out.append(self.log.emit(time_boot_ms, EventKind.MAGNET_OFF))
        missed = PayloadStatusFlags.GRAB_MISSED
        if snapshot.flags & missed and not before.flags & missed:
            out.append(self.log.emit(time_boot_ms, EventKind.GRAB_MISSED))
        return out

    def on_refusal(
        self, now: float, time_boot_ms: int, refusal: Refusal, *, streamed: bool
    ) -> list[EventOut]:
        """A request (or, ``streamed``, a target) refused at ``now`` (s): the region's are
        events (a run of streamed ones: its first)."""
        if refusal is not Refusal.WORK_REGION:
            return []
        if streamed:
            quiet = now - self._last_target_refusal_s >= TARGET_REFUSAL_GAP_S
            self._last_target_refusal_s = now
            if not quiet:
                return []
        return [self.log.emit(time_boot_ms, EventKind.REGION_REFUSED)]

    def on_control(
        self, time_boot_ms: int, before: Requester | None, after: Requester | None, *, lapsed: bool
    ) -> list[EventOut]:
        """Who holds control changed from ``before`` to ``after`` (``lapsed``: by the timeout)."""
        if before == after:
            return []
        out = []
        if before is not None:
            kind = EventKind.CONTROL_LOST if lapsed else EventKind.CONTROL_RELEASED
            out.append(self.log.emit(time_boot_ms, kind, before.sysid, before.compid))
        if after is not None:
            out.append(
                self.log.emit(time_boot_ms, EventKind.CONTROL_TAKEN, after.sysid, after.compid)
            )
        return out
