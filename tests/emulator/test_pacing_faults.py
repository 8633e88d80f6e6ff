"""Bytes paced to the baud, and seeded line faults."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mcu_emulator.faults import LineFaults
from mcu_emulator.pacing import Pacer


@given(
    st.lists(st.tuples(st.floats(0.0, 0.01), st.binary(min_size=1, max_size=50)), max_size=20),
    st.lists(st.floats(0.0001, 0.005), min_size=1, max_size=50),
)
def test_pacer_keeps_order_and_never_beats_the_wire(pushes, pops):
    pacer = Pacer(115200.0)
    byte_s = 10 / 115200.0
    now, sent, released = 0.0, bytearray(), bytearray()
    first_push = None
    for gap, data in pushes:
        now += gap
        first_push = now if first_push is None else first_push
        pacer.push(data, now)
        sent += data
        released += pacer.pop_due(now)
    for gap in pops:
        now += gap
        released += pacer.pop_due(now)
        if first_push is not None:
            assert len(released) <= (now - first_push) / byte_s + 1e-6
    released += pacer.pop_due(now + len(sent) * byte_s + 1.0)
    assert bytes(released) == bytes(sent)
    assert pacer.queued == 0


def test_pacer_releases_each_byte_when_its_stop_bit_is_out():
    pacer = Pacer(1000.0)  # 10 ms a byte
    pacer.push(b"abc", 1.0)
    assert pacer.pop_due(1.0099) == b""
    assert pacer.pop_due(1.0101) == b"a"
    assert pacer.next_due() == pytest.approx(1.02)
    assert pacer.pop_due(1.05) == b"bc"
    pacer.latency_s = 0.5
    pacer.push(b"d", 2.0)
    assert pacer.pop_due(2.4) == b""
    assert pacer.pop_due(2.52) == b"d"


def test_line_faults_are_reproducible_and_near_their_rate():
    data = bytes(range(256)) * 40
    a = LineFaults(drop_rate=0.05, corrupt_rate=0.05, seed=7)
    b = LineFaults(drop_rate=0.05, corrupt_rate=0.05, seed=7)
    out = a.apply(data)
    assert out == b.apply(data)
    assert len(out) == len(data) - a.dropped
    assert 0.03 < a.dropped / len(data) < 0.07
    assert 0.03 < a.corrupted / len(data) < 0.07
    assert LineFaults().apply(data) == data


@pytest.mark.parametrize("bad", [-0.1, 1.5])
def test_a_rate_outside_0_1_is_refused(bad):
    with pytest.raises(ValueError, match=r"need 0\.\.1"):
        LineFaults(drop_rate=bad)
