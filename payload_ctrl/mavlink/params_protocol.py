"""The PARAM protocol (LIST, READ, SET -> VALUE / ERROR) against a :class:`ParamStore`, sans-I/O.

Addressing (our compid or 0) is checked by the component; this module answers. Every PARAM_SET is
answered with PARAM_VALUE, also when refused (then with the value kept), and a refusal or an
unknown name also with PARAM_ERROR (sent first: MAVSDK ends its request on it, clients without
PARAM_ERROR see the kept value); the reasons come back as texts for a STATUSTEXT.

The list is streamed per requester: each (sysid, compid) that sent PARAM_REQUEST_LIST has its own
position, so another requester never cuts a download short; the same requester asking again starts
its own over. At most ``MAX_LIST_STREAMS`` (8) run at once (a ninth drops the oldest, counted);
they take turns at one token bucket, the link's budget, so slow links are not flooded.
PARAM_VALUE has no target: every value reaches every listener.

Types and encoding on the wire: every integer parameter travels as INT32 (the one integer type
every client reads: MAVSDK's Param plugin knows only INT32 and REAL32), REAL32 as REAL32. An
integer's float field is either its bytes (bytewise, the MAVLink default, PX4 and MAVSDK without
ArduPilot) or its value cast to float (C-cast, ArduPilot's): :class:`ParamEncoding`, chosen by the
component from the vehicle's autopilot.
"""

from __future__ import annotations

import itertools
import struct
from collections import OrderedDict
from dataclasses import dataclass
from enum import Enum

from payload_ctrl.core.events import Requester
from payload_ctrl.mavlink.ids import (
    MAV_PARAM_TYPE_INT8,
    MAV_PARAM_TYPE_INT16,
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    MAV_PARAM_TYPE_UINT8,
    MAV_PARAM_TYPE_UINT16,
    MAV_PARAM_TYPE_UINT32,
    ParamError,
)
from payload_ctrl.mavlink.messages import (
    ParamErrorOut,
    ParamRequestRead,
    ParamSet,
    ParamValueOut,
)
from payload_ctrl.mavlink.params_iface import ParamStore
from payload_ctrl.mavlink.rate import TokenBucket

ParamOut = ParamValueOut | ParamErrorOut
"""What the protocol answers with."""

MAX_LIST_STREAMS = 8
"""Most PARAM_REQUEST_LIST downloads streamed at once (one per requester)."""

_INT_FORMATS = {
    MAV_PARAM_TYPE_UINT8: "<B3x",
    MAV_PARAM_TYPE_INT8: "<b3x",
    MAV_PARAM_TYPE_UINT16: "<H2x",
    MAV_PARAM_TYPE_INT16: "<h2x",
    MAV_PARAM_TYPE_UINT32: "<I",
    MAV_PARAM_TYPE_INT32: "<i",
}
"""Bytewise encoding: the integer's little-endian bytes at the start of the float's four."""


class ParamEncoding(Enum):
    """How an integer parameter's value sits in PARAM_VALUE / PARAM_SET's float field."""

    BYTEWISE = "bytewise"
    """The integer's bytes (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE; PX4, the spec)."""
    C_CAST = "c_cast"
    """The integer's value as a float (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST; ArduPilot)."""


def wire_type(store_type: int) -> int:
    """The MAV_PARAM_TYPE sent for a parameter of ``store_type``: INT32 for every integer."""
    return MAV_PARAM_TYPE_INT32 if store_type in _INT_FORMATS else MAV_PARAM_TYPE_REAL32


def encode_value(value: float, store_type: int, encoding: ParamEncoding) -> float:
    """The float field of PARAM_VALUE for ``value`` (an INT32 on the wire if an integer type).

    Bytewise, the int32's bits become the float's (a NaN for -1, kept bit for bit by the codec's
    float32 packing; integers whose bits are a signalling NaN, 0x7F800001-0x7FBFFFFF and
    0xFF800001-0xFFBFFFFF, do not survive the float and are outside every parameter's range).
    """
    if store_type not in _INT_FORMATS or encoding is ParamEncoding.C_CAST:
        return value
    (as_float,) = struct.unpack("<f", struct.pack("<i", int(value)))
    return float(as_float)


def decode_value(raw: float, sent_type: int, store_type: int, encoding: ParamEncoding) -> float:
    """The value a PARAM_SET means: ``raw`` is its float field, ``sent_type`` its param_type.

    A REAL32 set of an integer parameter (pymavlink's default type) is taken as the number it
    says; an integer type is read per ``encoding``. Bits that are not a number a float32 holds
    (NaN) come back as NaN and are refused by the store.
    """
    fmt = _INT_FORMATS.get(sent_type)
    if store_type not in _INT_FORMATS or fmt is None or encoding is ParamEncoding.C_CAST:
        return raw
    try:
        (value,) = struct.unpack(fmt, struct.pack("<f", raw))
    except (OverflowError, struct.error):
        return float("nan")
    return float(value)


@dataclass(slots=True)
class ParamCounters:
    """Requests the table could not serve."""

    unknown: int = 0
    refused: int = 0
    store_errors: int = 0
    streams_dropped: int = 0
    """List downloads dropped unfinished for a newer requester's (``MAX_LIST_STREAMS``)."""


class ParamProtocol:
    """Answers PARAM requests from a fixed, ordered table.

    Parameters
    ----------
    store
        The parameter table.
    rate_hz, burst
        PARAM_VALUE pace while streaming the list.

    Attributes
    ----------
    encoding
        How integer values go in the float field (the component sets it from the autopilot).
    """

    def __init__(self, store: ParamStore, rate_hz: float, burst: int) -> None:
        self._store = store
        self._names = list(store.names())
        self._index = {name: i for i, name in enumerate(self._names)}
        self._streams: OrderedDict[Requester, int] = OrderedDict()
        """List downloads: requester -> the index it gets next, oldest (re)start first."""
        self._turn = 0
        """Which download (its place in ``_streams``) gets the next PARAM_VALUE."""
        self._bucket = TokenBucket(rate_hz, burst)
        self.counters = ParamCounters()
        self.encoding = ParamEncoding.BYTEWISE

    @property
    def streaming(self) -> bool:
        """A list is being sent."""
        return bool(self._streams)

    @property
    def listeners(self) -> tuple[Requester, ...]:
        """Who a list is being sent to, oldest request first."""
        return tuple(self._streams)

    def value(self, index: int) -> ParamValueOut | None:
        """PARAM_VALUE of parameter ``index`` (None, counted, if the store fails on it)."""
        name = self._names[index]
        try:
            value = float(self._store.get(name))
            ptype = int(self._store.param_type(name))
        except Exception:  # one bad parameter must not take the link down
            self.counters.store_errors += 1
            return None
        wire = encode_value(value, ptype, self.encoding)
        return ParamValueOut(name, wire, wire_type(ptype), len(self._names), index)

    def request_list(self, requester: Requester) -> None:
        """PARAM_REQUEST_LIST from ``requester``: (re)start its download of every parameter, in
        index order; the others' go on (the oldest is dropped if ``MAX_LIST_STREAMS`` run)."""
        streams = self._streams
        if not self._names:
            return
        if streams.pop(requester, None) is None and len(streams) >= MAX_LIST_STREAMS:
            streams.popitem(last=False)
            self.counters.streams_dropped += 1
        streams[requester] = 0

    def stream(self, now: float) -> list[ParamValueOut]:
        """The PARAM_VALUEs due at ``now`` (s): the downloads take turns, one value each."""
        out: list[ParamValueOut] = []
        streams = self._streams
        last = len(self._names) - 1
        while streams and self._bucket.take(now):
            turn = self._turn % len(streams)
            requester = next(itertools.islice(streams, turn, None))
            index = streams[requester]
            if index < last:
                streams[requester] = index + 1
                self._turn = turn + 1
            else:
                del streams[requester]  # done: the turn passes to the one after it
                self._turn = turn
            value = self.value(index)
            if value is not None:
                out.append(value)
        return out

    def read(self, event: ParamRequestRead) -> tuple[list[ParamOut], str]:
        """PARAM_REQUEST_READ by name (index -1) or index: the answer, or PARAM_ERROR and why."""
        index = event.index if event.index >= 0 else self._index.get(event.name, -1)
        if not 0 <= index < len(self._names):
            self.counters.unknown += 1
            what = event.name if event.index < 0 else f"#{event.index}"
            error = ParamErrorOut(event.source, event.name, event.index, ParamError.DOES_NOT_EXIST)
            return [error], f"no parameter {what}"
        value = self.value(index)
        return ([] if value is None else [value]), ""

    def set(self, event: ParamSet) -> tuple[list[ParamOut], str]:
        """PARAM_SET: the PARAM_VALUE now in force (after a PARAM_ERROR when refused) and why."""
        index = self._index.get(event.name)
        if index is None:
            self.counters.unknown += 1
            error = ParamErrorOut(event.source, event.name, -1, ParamError.DOES_NOT_EXIST)
            return [error], f"no parameter {event.name}"
        try:
            store_type = int(self._store.param_type(event.name))
            value = decode_value(event.value, event.param_type, store_type, self.encoding)
            accepted, _value, reason = self._store.set(event.name, value)
        except Exception as exc:  # one bad parameter must not take the link down
            self.counters.store_errors += 1
            accepted, reason = False, f"error {type(exc).__name__}"
        if accepted:
            answer = self.value(index)
            return ([] if answer is None else [answer]), ""
        self.counters.refused += 1
        return self.refuse(event.source, index, ParamError.VALUE_OUT_OF_RANGE, reason)

    def not_permitted(self, event: ParamSet, reason: str) -> tuple[list[ParamOut], str]:
        """A PARAM_SET the sender may not make (someone else holds control), not tried:
        PARAM_ERROR PERMISSION_DENIED, the kept PARAM_VALUE, why."""
        index = self._index.get(event.name)
        if index is None:
            self.counters.unknown += 1
            error = ParamErrorOut(event.source, event.name, -1, ParamError.DOES_NOT_EXIST)
            return [error], f"no parameter {event.name}"
        self.counters.refused += 1
        return self.refuse(event.source, index, ParamError.PERMISSION_DENIED, reason)

    def refuse(
        self, target: Requester, index: int, error: ParamError, reason: str
    ) -> tuple[list[ParamOut], str]:
        """A refused PARAM_SET of parameter ``index``: PARAM_ERROR, the kept PARAM_VALUE, why."""
        name = self._names[index]
        out: list[ParamOut] = [ParamErrorOut(target, name, -1, error)]
        kept = self.value(index)
        if kept is not None:
            out.append(kept)
        return out, f"{name}: {reason}"
