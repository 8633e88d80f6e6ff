"""The PARAM protocol (LIST, READ, SET -> VALUE) against a :class:`ParamStore`, sans-I/O.

Addressing (our compid or 0) is checked by the component; this module answers. Every PARAM_SET is
answered with PARAM_VALUE, also when refused (then with the value kept); refusals and unknown
names come back as texts for a STATUSTEXT. Integer parameters travel as their value cast to
float (C-cast encoding). The list is paced by a token bucket so slow links are not flooded.
"""

from __future__ import annotations

from dataclasses import dataclass

from payload_ctrl.mavlink.messages import ParamRequestRead, ParamSet, ParamValueOut
from payload_ctrl.mavlink.params_iface import ParamStore
from payload_ctrl.mavlink.rate import TokenBucket


@dataclass(slots=True)
class ParamCounters:
    """Requests the table could not serve."""

    unknown: int = 0
    refused: int = 0
    store_errors: int = 0


class ParamProtocol:
    """Answers PARAM requests from a fixed, ordered table.

    Parameters
    ----------
    store
        The parameter table.
    rate_hz, burst
        PARAM_VALUE pace while streaming the list.
    """

    def __init__(self, store: ParamStore, rate_hz: float, burst: int) -> None:
        self._store = store
        self._names = list(store.names())
        self._index = {name: i for i, name in enumerate(self._names)}
        self._queue: list[int] = []
        self._bucket = TokenBucket(rate_hz, burst)
        self.counters = ParamCounters()

    @property
    def streaming(self) -> bool:
        """A list is being sent."""
        return bool(self._queue)

    def value(self, index: int) -> ParamValueOut | None:
        """PARAM_VALUE of parameter ``index`` (None, counted, if the store fails on it)."""
        name = self._names[index]
        try:
            value = float(self._store.get(name))
            ptype = int(self._store.param_type(name))
        except Exception:  # one bad parameter must not take the link down
            self.counters.store_errors += 1
            return None
        return ParamValueOut(name, value, ptype, len(self._names), index)

    def request_list(self) -> None:
        """PARAM_REQUEST_LIST: (re)start streaming every parameter, in index order."""
        self._queue = list(reversed(range(len(self._names))))

    def stream(self, now: float) -> list[ParamValueOut]:
        """The PARAM_VALUEs due at ``now`` (s) while streaming the list."""
        out: list[ParamValueOut] = []
        queue = self._queue
        while queue and self._bucket.take(now):
            value = self.value(queue.pop())
            if value is not None:
                out.append(value)
        return out

    def read(self, event: ParamRequestRead) -> tuple[list[ParamValueOut], str]:
        """PARAM_REQUEST_READ by name (index -1) or index: the answer, or why there is none."""
        index = event.index if event.index >= 0 else self._index.get(event.name, -1)
        if not 0 <= index < len(self._names):
            self.counters.unknown += 1
            what = event.name if event.index < 0 else f"#{event.index}"
            return [], f"no parameter {what}"
        value = self.value(index)
        return ([] if value is None else [value]), ""

    def set(self, event: ParamSet) -> tuple[list[ParamValueOut], str]:
        """PARAM_SET: the PARAM_VALUE now in force, and the reason when refused."""
        index = self._index.get(event.name)
        if index is None:
            self.counters.unknown += 1
            return [], f"no parameter {event.name}"
        try:
            accepted, _value, reason = self._store.set(event.name, event.value)
        except Exception as exc:  # one bad parameter must not take the link down
            self.counters.store_errors += 1
            accepted, reason = False, f"error {type(exc).__name__}"
        value = self.value(index)
        text = ""
        if not accepted:
            self.counters.refused += 1
            text = f"{event.name}: {reason}"
        return ([] if value is None else [value]), text
