"""The parameter list streamed per requester (sans-I/O): each its own place, one budget."""

from __future__ import annotations

from collections.abc import Sequence

from hypothesis import given, settings
from hypothesis import strategies as st

from payload_ctrl.core.events import Requester
from payload_ctrl.mavlink.messages import ParamValueOut
from payload_ctrl.mavlink.params_protocol import MAX_LIST_STREAMS, ParamProtocol

RATE_HZ, BURST = 200.0, 20
COUNT = 57
A, B = Requester(255, 190), Requester(254, 190)


class Table:
    """``count`` REAL32 parameters P0, P1, ... (the list is what matters here)."""

    def __init__(self, count: int = COUNT) -> None:
        self._names = [f"P{i}" for i in range(count)]

    def names(self) -> Sequence[str]:
        return self._names

    def get(self, name: str) -> float:
        return float(self._names.index(name))

    def param_type(self, _name: str) -> int:
        return 9

    def set(self, name: str, _value: float) -> tuple[bool, float, str]:
        return False, self.get(name), "read-only"


def protocol(burst: int = BURST) -> ParamProtocol:
    return ParamProtocol(Table(), RATE_HZ, burst)


def indices(values: list[ParamValueOut]) -> list[int]:
    return [v.index for v in values]


def test_another_requester_neither_restarts_nor_cuts_a_download():
    params = protocol(burst=1)
    params.request_list(A)
    got = indices(params.stream(0.0))  # A's first value
    params.request_list(B)
    t = 0.0
    while params.streaming:
        t += 1.0 / RATE_HZ
        got += indices(params.stream(t))
        if t < 0.02:
            params.request_list(B)  # B asks again and again: only its own starts over
    a_and_b = got[: 2 * (COUNT - 1) + 1]
    assert a_and_b[::2] == list(range(COUNT))  # A's, every other value, in order
    assert params.listeners == ()


def test_the_same_requester_asking_again_starts_its_own_over():
    params = protocol()
    params.request_list(A)
    assert indices(params.stream(0.0)) == list(range(BURST))
    params.request_list(A)
    assert indices(params.stream(1.0)) == list(range(BURST))
    assert params.listeners == (A,)


def test_at_most_eight_downloads_the_oldest_dropped_and_counted():
    params = protocol()
    requesters = [Requester(100 + i, 1) for i in range(MAX_LIST_STREAMS + 2)]
    for requester in requesters:
        params.request_list(requester)
    assert params.listeners == tuple(requesters[2:])
    assert params.counters.streams_dropped == 2
    params.request_list(requesters[5])  # asking again is not a new download
    assert params.counters.streams_dropped == 2
    assert params.listeners[-1] == requesters[5]


def test_the_downloads_share_the_links_budget():
    params = protocol()
    for i in range(MAX_LIST_STREAMS):
        params.request_list(Requester(100 + i, 1))
    sent = sum(len(params.stream(t / 100)) for t in range(101))  # 1 s
    assert sent == BURST + RATE_HZ


def test_no_parameters_no_download():
    params = ParamProtocol(Table(0), RATE_HZ, BURST)
    params.request_list(A)
    assert not params.streaming and params.stream(0.0) == []


@settings(max_examples=300, derandomize=True, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(0.0, 0.1), st.integers(0, MAX_LIST_STREAMS - 1)),
        min_size=1,
        max_size=60,
    ),
    st.sets(st.integers(0, MAX_LIST_STREAMS - 1), max_size=MAX_LIST_STREAMS - 1),
    st.floats(0.01, 0.3),
)
def test_each_requester_that_stops_asking_receives_every_index(
    asks: list[tuple[float, int]], persistent: set[int], period_s: float
):
    """Any interleaving of up to eight requesters asking at any times, then the ``persistent``
    ones go on asking every ``period_s``: after its last request each of the others gets
    every index (PARAM_VALUE is broadcast) within its share of the budget, and the total stays
    within the budget."""
    params = protocol()
    sent: list[tuple[float, int]] = []
    last_ask: dict[int, int] = {}
    t = 0.0

    def ask(who: int) -> None:
        sent.extend((t, v.index) for v in params.stream(t))
        params.request_list(Requester(100 + who, 1))
        last_ask[who] = len(sent)

    for pause, who in asks:
        t += pause
        ask(who)
    stopped = set(last_ask) - persistent
    end = t + MAX_LIST_STREAMS * COUNT / RATE_HZ + 0.1
    next_ask = t + period_s
    while t < end:
        t += 0.005
        if t >= next_ask:
            for who in sorted(persistent & set(last_ask)):
                ask(who)
            next_ask += period_s
        sent.extend((t, v.index) for v in params.stream(t))
    for who in stopped:
        assert {index for _t, index in sent[last_ask[who] :]} == set(range(COUNT)), who
    assert len(sent) <= BURST + RATE_HZ * t
    assert params.counters.streams_dropped == 0
    if not persistent & set(last_ask):
        assert not params.streaming  # nobody asks any more: the downloads end
