"""The arm's events (MAVLink events interface, mavlink.io "Events Interface"), sans-I/O.

What matters to a pilot goes out as an EVENT: an id from the events metadata
(:func:`events_json`, served by FTP and named in the general metadata), its arguments packed
little-endian as the metadata types them, the log level, and a sequence number (16 bits, one
per event, from 0 at each start). The last :data:`HISTORY` events are kept: a receiver that sees
a gap (libevents' ReceiveProtocol, as MAVSDK and QGroundControl run it) sends REQUEST_EVENT and
gets each kept event again, or RESPONSE_EVENT_ERROR with the oldest kept when it is gone.
CURRENT_EVENT_SEQUENCE (at the heartbeat's pace) says the latest sequence, so a lost last
event is noticed too; its RESET flag is set until the first event of a start, when no receiver
can have missed one. STATUSTEXT says the same things in words for clients without events.

The events metadata follows mavlink/libevents (``libs/cpp/parse/parser.cpp`` reads it):
``version``, ``components`` by id, each with ``component_id``, ``namespace``, ``enums`` and
``event_groups`` (``default``) whose ``events`` have ``sub_id``, ``name``, ``message`` with
``{n}`` for argument n, ``description`` and typed ``arguments``. An EVENT's id is
``component_id << 24 | sub_id``. Keys repeat the ids so parsers that read them from the keys
(libevents' earlier format) find the same.
"""

from __future__ import annotations

import json
import struct
from collections import deque
from dataclasses import dataclass
from enum import IntEnum

from payload_ctrl.core.events import Requester, Severity
from payload_ctrl.mavlink.messages import (
    CurrentEventSequenceOut,
    EventOut,
    MavlinkOut,
    ResponseEventErrorOut,
)

EVENTS_COMPONENT_ID = 160
"""libevents component id of the arm's events (0 is libevents' common set, 1 PX4's)."""
EVENTS_NAMESPACE = "payload_ctrl"
HISTORY = 64
"""Events kept for REQUEST_EVENT (at most 64 EVENT messages answer one request)."""
SEQUENCE_MODULO = 0x10000
MAV_EVENT_CURRENT_SEQUENCE_FLAGS_RESET = 1


class EventKind(IntEnum):
    """The arm's events, by their sub id."""

    BOARD_FAULT = 1
    SERVO_SWAPPED = 2
    WRONG_SERVO_MODEL = 3
    BOARD_LOST = 4
    GRAB_MISSED = 5
    MAGNET_ON = 6
    MAGNET_OFF = 7
    REGION_REFUSED = 8
    CONTROL_TAKEN = 9
    CONTROL_RELEASED = 10
    CONTROL_LOST = 11


@dataclass(frozen=True, slots=True)
class EventDef:
    """One event: libevents name, message, description, log level, arguments (type, name)."""

    name: str
    message: str
    description: str
    level: Severity
    arguments: tuple[tuple[str, str], ...] = ()


_IDS = (("uint8_t", "sysid"), ("uint8_t", "compid"))

EVENT_DEFS: dict[EventKind, EventDef] = {
    EventKind.BOARD_FAULT: EventDef(
        "board_fault",
        "Board fault (servo {1}): the arm holds still",
        "The board reports a servo error, a silent servo, or servos not confirmed to be the"
        " arm's (servo 0: the board itself). Nothing moves until it clears; the STATUSTEXT"
        " gives the reason. {2} board and servo errors so far.",
        Severity.ERROR,
        (("uint8_t", "servo"), ("uint32_t", "errors")),
    ),
    EventKind.SERVO_SWAPPED: EventDef(
        "servo_swapped",
        "Servos swapped: the board drives ids {1}, {2}, {3}, the configuration has {4}, {5}, {6}",
        "The board's INFO names other servo ids, in joint order, than the configuration:"
        " servos plugged into the wrong joints or renumbered. Nothing moves.",
        Severity.ERROR,
        tuple(("uint8_t", f"{side}_{j}") for side in ("board", "config") for j in (1, 2, 3)),
    ),
    EventKind.WRONG_SERVO_MODEL: EventDef(
        "wrong_servo_model",
        "Servo {1} is model {2}, not an AX-12A (12)",
        "A servo of another model answers at a joint's id (the board reads the Model Number"
        " when it answers). Nothing moves until an AX-12A is back.",
        Severity.ERROR,
        (("uint8_t", "servo"), ("uint16_t", "model")),
    ),
    EventKind.BOARD_LOST: EventDef(
        "board_lost",
        "Board status lost: FAULT",
        "No board status within the board timeout: nothing new is sent to the board.",
        Severity.CRITICAL,
    ),
    EventKind.GRAB_MISSED: EventDef(
        "grab_missed",
        "Grab missed: the magnet, on, never reached the target",
        "The magnet is on but the arm's estimate never put it within the capture radius of the"
        " tracked target in the grab's time; a grab with the target tracked is judged anew, any"
        " other refused until a release.",
        Severity.WARNING,
    ),
    EventKind.MAGNET_ON: EventDef(
        "magnet_on", "Magnet on", "The board reports it ON.", Severity.INFO
    ),
    EventKind.MAGNET_OFF: EventDef(
        "magnet_off", "Magnet off", "The board reports it OFF.", Severity.INFO
    ),
    EventKind.REGION_REFUSED: EventDef(
        "region_refused",
        "Refused: the point is outside the work region",
        "A move, hold or streamed target was refused for the work region (region.* in the"
        " configuration; REG_* parameters). Streamed targets: at most one event a run of"
        " refusals (see the STATUSTEXT digest).",
        Severity.WARNING,
    ),
    EventKind.CONTROL_TAKEN: EventDef(
        "control_taken",
        "Control taken by {1}/{2}",
        "Only this sender may move the arm now.",
        Severity.NOTICE,
        _IDS,
    ),
    EventKind.CONTROL_RELEASED: EventDef(
        "control_released",
        "Control released by {1}/{2}",
        "Anyone may move the arm now.",
        Severity.NOTICE,
        _IDS,
    ),
    EventKind.CONTROL_LOST: EventDef(
        "control_lost",
        "Control of {1}/{2} lapsed",
        "Nothing was heard from the controller within the control timeout: control is free.",
        Severity.WARNING,
        _IDS,
    ),
}
"""Every event the arm sends, as the events metadata describes it."""

_PACK = {"uint8_t": "B", "uint16_t": "H", "uint32_t": "I"}


def event_id(kind: EventKind) -> int:
    """The EVENT ``id`` of ``kind``: component id << 24 | sub id."""
    return EVENTS_COMPONENT_ID << 24 | int(kind)


def pack_arguments(kind: EventKind, values: tuple[int, ...]) -> bytes:
    """``values`` packed as ``kind``'s arguments (little-endian; each clipped to its type)."""
    args = EVENT_DEFS[kind].arguments
    if len(values) != len(args):
        raise ValueError(f"{kind.name} takes {len(args)} arguments, got {len(values)}")
    fmt = "<" + "".join(_PACK[t] for t, _ in args)
    limits = [(1 << (8 * struct.calcsize(_PACK[t]))) - 1 for t, _ in args]
    return struct.pack(
        fmt, *(min(max(int(v), 0), hi) for v, hi in zip(values, limits, strict=True))
    )


def events_json() -> bytes:
    """The events metadata file (libevents' format, see the module docstring)."""
    events = {
        str(int(kind)): {
            "sub_id": int(kind),
            "name": d.name,
            "message": d.message,
            "description": d.description,
            "arguments": [{"type": t, "name": n} for t, n in d.arguments],
        }
        for kind, d in EVENT_DEFS.items()
    }
    component = {
        "component_id": EVENTS_COMPONENT_ID,
        "namespace": EVENTS_NAMESPACE,
        "enums": {},
        "event_groups": {"default": {"name": "default", "events": events}},
    }
    doc = {"version": 1, "components": {str(EVENTS_COMPONENT_ID): component}}
    return json.dumps(doc, separators=(",", ":")).encode("ascii")


def log_levels(level: Severity) -> int:
    """EVENT ``log_levels``: the same level inside (high nibble) and outside (low)."""
    return int(level) << 4 | int(level)


@dataclass(frozen=True, slots=True)
class EventCounters:
    """What the event log did (a snapshot)."""

    sent: int
    resent: int
    gone: int


class EventLog:
    """Sequence-numbered events with a bounded history, answered again on request (sans-I/O)."""

    def __init__(self, history: int = HISTORY) -> None:
        self._history: deque[EventOut] = deque(maxlen=history)
        self._next_sequence = 0
        self._sent = 0
        self._resent = 0
        self._gone = 0

    @property
    def counters(self) -> EventCounters:
        """Events sent, sent again on request, and requested when gone."""
        return EventCounters(self._sent, self._resent, self._gone)

    def emit(self, time_boot_ms: int, kind: EventKind, *values: int) -> EventOut:
        """A new event of ``kind`` with argument ``values``, numbered and kept."""
        event = EventOut(
            event_id(kind),
            time_boot_ms & 0xFFFFFFFF,
            self._next_sequence,
            log_levels(EVENT_DEFS[kind].level),
            pack_arguments(kind, values),
        )
        self._next_sequence = (self._next_sequence + 1) % SEQUENCE_MODULO
        self._history.append(event)
        self._sent += 1
        return event

    def current(self) -> CurrentEventSequenceOut:
        """CURRENT_EVENT_SEQUENCE: the latest sequence (RESET while none was sent yet)."""
        latest = (self._next_sequence - 1) % SEQUENCE_MODULO
        flags = 0 if self._sent else MAV_EVENT_CURRENT_SEQUENCE_FLAGS_RESET
        return CurrentEventSequenceOut(latest, flags)

    def request(self, requester: Requester, first: int, last: int) -> list[MavlinkOut]:
        """REQUEST_EVENT ``first`` .. ``last`` (16-bit, may wrap): the kept events of the range,
        in order, after one RESPONSE_EVENT_ERROR when its start is no longer (or not yet) kept."""
        span = (last - first) % SEQUENCE_MODULO
        out: list[MavlinkOut] = []
        not_yet = (first - self._next_sequence) % SEQUENCE_MODULO < SEQUENCE_MODULO // 2
        if not_yet:
            return out  # no event has that number yet: nothing to say (libevents would
            # take an error for a loss and step its sequence back)
        if all(e.sequence != first for e in self._history):
            self._gone += 1
            oldest = self._history[0].sequence if self._history else self._next_sequence
            out.append(ResponseEventErrorOut(requester, first, oldest))
        for event in self._history:
            if (event.sequence - first) % SEQUENCE_MODULO <= span:
                out.append(event)
                self._resent += 1
        return out
