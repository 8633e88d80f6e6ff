"""The MAVLink mission protocol, the vehicle's side (sans-I/O), as https://mavlink.io/en/services/mission.html.

Upload: MISSION_COUNT -> MISSION_REQUEST_INT for each item in turn (re-sent after
``retry_s`` when an item is lost, the transfer cancelled after ``timeout_s`` of silence) -> a
MISSION_ACK that says whether the whole plan was taken; the stored plan changes only then. A
repeated last item (its ACK was lost) is answered with the ACK again. Items the autopilot would
refuse get the MAV_MISSION_RESULT it would send. Download: MISSION_REQUEST_LIST ->
MISSION_COUNT, MISSION_REQUEST_INT / MISSION_REQUEST -> the item. Partial upload:
MISSION_WRITE_PARTIAL_LIST(start, end) -> the items start..end requested as in an upload, which
then replace those of the stored plan (end = its length appends one); a range outside the plan
gets MAV_MISSION_ERROR, as ArduPilot's MissionItemProtocol::handle_mission_write_partial_list
answers. MISSION_CLEAR_ALL, MISSION_SET_CURRENT. Only the mission plan (mission_type 0) is
stored; fence and rally plans are reported empty and refused. One upload at a time, as in
ArduPilot's MissionItemProtocol: while one runs, a MISSION_COUNT from its sender starts it over,
from anyone else it is DENIED (so are its items and a clear); a partial write or a download
is DENIED.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

MAV_MISSION_ACCEPTED = 0
MAV_MISSION_ERROR = 1
MAV_MISSION_UNSUPPORTED = 3
MAV_MISSION_INVALID_SEQUENCE = 13
MAV_MISSION_DENIED = 14
MAV_MISSION_OPERATION_CANCELLED = 15
MAV_MISSION_TYPE_MISSION = 0


@dataclass(frozen=True)
class Item:
    """One stored mission item (MISSION_ITEM_INT's fields; x / y are degE7 in global frames)."""

    seq: int
    frame: int
    command: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float

    @classmethod
    def of(cls, msg: Any) -> Item:
        """From MISSION_ITEM_INT, or from the float MISSION_ITEM (global x / y scaled to degE7)."""
        x, y = msg.x, msg.y
        if msg.get_type() == "MISSION_ITEM":
            scale = 1e7 if msg.frame in GLOBAL_FRAMES else 1e4
            x, y = round(x * scale), round(y * scale)
        p = (msg.param1, msg.param2, msg.param3, msg.param4)
        return cls(msg.seq, msg.frame, msg.command, msg.autocontinue, p, x, y, msg.z)

    def message(self, target: tuple[int, int], current: bool, as_int: bool) -> Any:
        """This item as MISSION_ITEM_INT (or the float MISSION_ITEM) for ``target``."""
        p = self.params
        if as_int:
            return mavlink2.MAVLink_mission_item_int_message(
                *target, self.seq, self.frame, self.command, int(current), self.autocontinue,
                *p, self.x, self.y, self.z,
            )  # fmt: skip
        scale = 1e-7 if self.frame in GLOBAL_FRAMES else 1e-4
        return mavlink2.MAVLink_mission_item_message(
            *target, self.seq, self.frame, self.command, int(current), self.autocontinue,
            *p, self.x * scale, self.y * scale, self.z,
        )  # fmt: skip


GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
"""MAV_FRAME_GLOBAL, GLOBAL_RELATIVE_ALT, GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT, TERRAIN_ALT(_INT)."""

Check = Callable[[Item], int]
"""An autopilot's verdict on one item: MAV_MISSION_ACCEPTED or the MAV_MISSION_RESULT to send."""


_DENIED_DURING_UPLOAD = frozenset(
    {"MISSION_WRITE_PARTIAL_LIST", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT"}
)
"""What ArduPilot answers MAV_MISSION_DENIED while any upload is in progress."""


@dataclass
class _Upload:
    partner: tuple[int, int]
    items: list[Item | None]
    next_seq: int = 0
    last_request_s: float = 0.0
    last_heard_s: float = 0.0
    first_seq: int = 0
    """The plan's seq of ``items[0]`` (a partial upload's start; 0 for a whole plan)."""
    whole: bool = True
    """A whole plan (MISSION_COUNT) replaces the stored one; a partial one only its items."""


@dataclass
class MissionServer:
    """The vehicle's mission store and its side of the protocol.

    ``handle(now, msg)`` and ``poll(now)`` return the messages to send (each with its target in
    its fields). ``on_change(jump)`` is called when a new plan is stored (``jump`` False) or the
    current item is set (``jump`` True).
    """

    check: Check
    retry_s: float = 0.5
    timeout_s: float = 5.0
    items: list[Item] = field(default_factory=list)
    current: int = 0
    on_change: Callable[[bool], None] | None = None
    texts: list[str] = field(default_factory=list)
    """Why transfers ended badly, for STATUSTEXT."""
    counters: dict[str, int] = field(
        default_factory=lambda: {"uploads": 0, "downloads": 0, "resent_requests": 0, "refused": 0}
    )
    _upload: _Upload | None = None
    _last_done: tuple[tuple[int, int], int] | None = None
    """(partner, count) of the last completed upload, to re-ACK a repeated last item."""

    def handle(self, now: float, msg: Any) -> list[Any]:
        """Messages to send in answer to ``msg`` (a mission-protocol message addressed to us)."""
        kind = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = getattr(msg, "mission_type", 0)
        if self._busy(src, kind, mission_type):
            ack = [self._ack(src, MAV_MISSION_DENIED, mission_type)]
            if kind == "MISSION_CLEAR_ALL":  # ArduPilot's handle_mission_clear_all says ERROR too
                ack.append(self._ack(src, MAV_MISSION_ERROR, mission_type))
            return ack
        if kind == "MISSION_COUNT":
            return self._on_count(now, src, msg.count, mission_type)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._on_item(now, src, msg)
        if kind == "MISSION_WRITE_PARTIAL_LIST":
            return self._on_partial(now, src, msg.start_index, msg.end_index, mission_type)
        if kind == "MISSION_REQUEST_LIST":
            count = len(self.items) if mission_type == MAV_MISSION_TYPE_MISSION else 0
            self.counters["downloads"] += 1
            return [mavlink2.MAVLink_mission_count_message(*src, count, mission_type)]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if mission_type != MAV_MISSION_TYPE_MISSION or not 0 <= msg.seq < len(self.items):
                return [self._ack(src, MAV_MISSION_INVALID_SEQUENCE, mission_type)]
            item = self.items[msg.seq]
            return [item.message(src, msg.seq == self.current, kind == "MISSION_REQUEST_INT")]
        if kind == "MISSION_CLEAR_ALL":
            if mission_type == MAV_MISSION_TYPE_MISSION:
                self._clear()
            return [self._ack(src, MAV_MISSION_ACCEPTED, mission_type)]
        if kind == "MISSION_SET_CURRENT":
            return self.set_current(msg.seq)
        return []  # MISSION_ACK from a downloading client: nothing to do

    def _clear(self) -> None:
        """An empty plan (MISSION_CLEAR_ALL, or MISSION_COUNT 0): it also ends the sender's own
        upload (another sender's was DENIED before it got here)."""
        self._upload = None
        self.items, self.current = [], 0
        self._changed()

    def _busy(self, src: tuple[int, int], kind: str, mission_type: int) -> bool:
        """Whether an upload in progress denies ``kind`` from ``src``, as ArduPilot's
        MissionItemProtocol does: a new upload or a clear from another sender
        (``cancel_upload``), a partial write or a download from anyone."""
        up = self._upload
        if up is None or mission_type != MAV_MISSION_TYPE_MISSION:
            return False
        if kind in ("MISSION_COUNT", "MISSION_CLEAR_ALL"):
            return src != up.partner
        return kind in _DENIED_DURING_UPLOAD

    def set_current(self, seq: int) -> list[Any]:
        """Make ``seq`` the current item; MISSION_CURRENT, or nothing when out of range."""
        if not 0 <= seq < max(1, len(self.items)):
            self.texts.append(f"mission: no item {seq}")
            return []
        self.current = seq
        self._changed(jump=True)
        return [self.current_message()]

    def current_message(self) -> Any:
        return mavlink2.MAVLink_mission_current_message(self.current, len(self.items))

    def poll(self, now: float) -> list[Any]:
        """Re-send the pending request of an upload, or cancel a silent one."""
        up = self._upload
        if up is None:
            return []
        if now - up.last_heard_s > self.timeout_s:
            self._upload = None
            self.texts.append("mission upload timed out")
            return [self._ack(up.partner, MAV_MISSION_OPERATION_CANCELLED)]
        if now - up.last_request_s >= self.retry_s:
            self.counters["resent_requests"] += 1
            return [self._request(now, up)]
        return []

    def _on_count(
        self, now: float, src: tuple[int, int], count: int, mission_type: int
    ) -> list[Any]:
        if mission_type != MAV_MISSION_TYPE_MISSION:
            result = MAV_MISSION_ACCEPTED if count == 0 else MAV_MISSION_UNSUPPORTED
            return [self._ack(src, result, mission_type)]
        if count == 0:
            self._clear()
            return [self._ack(src, MAV_MISSION_ACCEPTED)]
        self._upload = _Upload(src, [None] * count, 0, now, now)
        self._last_done = None
        return [self._request(now, self._upload)]

    def _on_item(self, now: float, src: tuple[int, int], msg: Any) -> list[Any]:
        up = self._upload
        if up is not None and up.partner != src:
            return [self._ack(src, MAV_MISSION_DENIED)]  # another sender's upload runs
        if up is None:
            if self._last_done is not None and self._last_done == (src, msg.seq + 1):
                return [self._ack(src, MAV_MISSION_ACCEPTED)]  # our ACK was lost
            return []
        up.last_heard_s = now
        if getattr(msg, "mission_type", 0) != MAV_MISSION_TYPE_MISSION:
            self._upload = None
            return [self._ack(src, MAV_MISSION_UNSUPPORTED)]
        if msg.seq != up.first_seq + up.next_seq:
            return [self._request(now, up)]  # a repeat or a skip: ask for the one we need
        item = Item.of(msg)
        verdict = self.check(item)
        if verdict != MAV_MISSION_ACCEPTED:
            self._upload = None
            self.counters["refused"] += 1
            self.texts.append(f"mission item {item.seq}: command {item.command} refused")
            return [self._ack(src, verdict)]
        up.items[up.next_seq] = item
        up.next_seq += 1
        if up.next_seq < len(up.items):
            return [self._request(now, up)]
        taken = [i for i in up.items if i is not None]
        first = up.first_seq
        if up.whole:
            self.items = taken
        else:
            self.items = [*self.items[:first], *taken, *self.items[first + len(taken) :]]
        self.current = min(self.current, len(self.items) - 1)
        self._upload = None
        self._last_done = (src, first + len(taken))
        self.counters["uploads"] += 1
        self._changed()
        return [self._ack(src, MAV_MISSION_ACCEPTED)]

    def _on_partial(
        self, now: float, src: tuple[int, int], start: int, end: int, mission_type: int
    ) -> list[Any]:
        if mission_type != MAV_MISSION_TYPE_MISSION:
            return [self._ack(src, MAV_MISSION_UNSUPPORTED, mission_type)]
        if not 0 <= start <= end <= len(self.items):
            self.texts.append(f"mission: no items {start}..{end} to write")
            return [self._ack(src, MAV_MISSION_ERROR)]
        up = _Upload(src, [None] * (end - start + 1), 0, now, now, first_seq=start, whole=False)
        self._upload = up
        self._last_done = None
        return [self._request(now, up)]

    def _request(self, now: float, up: _Upload) -> Any:
        up.last_request_s = now
        seq = up.first_seq + up.next_seq
        return mavlink2.MAVLink_mission_request_int_message(*up.partner, seq, 0)

    @staticmethod
    def _ack(target: tuple[int, int], result: int, mission_type: int = 0) -> Any:
        return mavlink2.MAVLink_mission_ack_message(*target, result, mission_type)

    def _changed(self, jump: bool = False) -> None:
        if self.on_change is not None:
            self.on_change(jump)
