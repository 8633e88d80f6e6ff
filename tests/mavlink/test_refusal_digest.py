"""Streamed-target refusals said without a flood, and none of them lost from the count."""

from __future__ import annotations

import math
import re

from hypothesis import given
from hypothesis import strategies as st

from payload_ctrl.core.events import Refusal
from payload_ctrl.mavlink.refusal_digest import TargetRefusalDigest


def told(texts: list[str]) -> int:
    """How many refusals ``texts`` account for."""
    n = 0
    for t in texts:
        more = re.match(r"target refused (\d+) more", t)
        n += int(more.group(1)) if more else 1
    return n


def test_a_stream_refused_for_one_reason_is_said_once_then_counted_every_period():
    digest = TargetRefusalDigest(period_s=2.0)
    texts: list[str] = []
    for k in range(100):  # 20 Hz for 5 s
        now = k * 0.05
        texts += digest.refused(now, Refusal.OUT_OF_REACH, f"out of reach #{k}")
        texts += digest.due(now)
    assert texts[0] == "target refused: out of reach #0"
    assert texts[1:] == [
        "target refused 40 more times (OUT_OF_REACH); latest: out of reach #40",
        "target refused 40 more times (OUT_OF_REACH); latest: out of reach #80",
    ]
    assert digest.next_due_s == 6.0
    rest = digest.due(6.0)
    assert rest == ["target refused 19 more times (OUT_OF_REACH); latest: out of reach #99"]
    assert told(texts + rest) == 100
    assert digest.next_due_s == math.inf


def test_each_reason_is_digested_on_its_own_and_a_quiet_stream_starts_afresh():
    digest = TargetRefusalDigest(period_s=2.0)
    assert digest.refused(0.0, Refusal.OUT_OF_REACH, "a") == ["target refused: a"]
    assert digest.refused(0.1, Refusal.OUT_OF_REACH, "b") == []
    assert digest.refused(0.2, Refusal.WORK_REGION, "c") == ["target refused: c"]
    for k in range(20):  # the two reasons alternate: each still said once, then counted
        assert (
            digest.refused(0.3 + 0.05 * k, (Refusal.OUT_OF_REACH, Refusal.WORK_REGION)[k % 2], "x")
            == []
        )
    assert digest.next_due_s == 2.0
    assert digest.due(2.0) == ["target refused 11 more times (OUT_OF_REACH); latest: x"]
    assert digest.due(2.2) == ["target refused 10 more times (WORK_REGION); latest: x"]
    assert digest.due(10.0) == []
    assert digest.refused(10.0, Refusal.WORK_REGION, "d") == ["target refused: d"]


@given(
    st.lists(
        st.tuples(
            st.floats(0.0, 3.0), st.sampled_from([Refusal.OUT_OF_REACH, Refusal.STALE_ATTITUDE])
        ),
        max_size=200,
    )
)
def test_every_refusal_is_accounted_for_and_a_reason_costs_at_most_two_texts_a_period(steps):
    digest = TargetRefusalDigest(period_s=2.0)
    now = 0.0
    said: list[tuple[float, str]] = []
    for gap, reason in steps:
        now += gap
        said += [(now, t) for t in digest.refused(now, reason, reason.name)]
        said += [(now, t) for t in digest.due(now)]
    said += [(math.inf, t) for t in digest.due(math.inf)]
    assert told([t for _, t in said]) == len(steps)
    for t0, _ in said:
        window = [t for t, _ in said if t0 <= t < t0 + 2.0]
        assert len(window) <= 2 * 2, "each of the two reasons: its first text and one count"
