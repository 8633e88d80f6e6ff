"""Properties of the filter on arbitrary sample sequences (hypothesis)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from payload_ctrl.estimation.attitude import AttitudeFilter
from payload_ctrl.estimation.samples import AttitudeSample
from tests.estimation.helpers import present
from tests.settings import attitude_filter_config

finite_angle = st.floats(-math.pi, math.pi)
rate_or_missing = st.one_of(st.just(math.nan), st.floats(-5.0, 5.0))
any_float = st.one_of(st.floats(allow_nan=True, allow_infinity=True), finite_angle)


@st.composite
def samples(draw: st.DrawFn) -> list[AttitudeSample]:
    n = draw(st.integers(1, 40))
    t = draw(st.floats(0.0, 1000.0))
    out = []
    for _ in range(n):
        t += draw(st.floats(-0.05, 0.7))  # reordered, duplicated and gapped times too
        out.append(
            AttitudeSample(
                max(t, 0.0),
                draw(finite_angle),
                draw(st.floats(-1.5, 1.5)),
                draw(finite_angle),
                draw(rate_or_missing),
                draw(rate_or_missing),
                draw(rate_or_missing),
                delay_s=draw(st.sampled_from([0.0, 0.0, 0.004])),
            )
        )
    return out


@settings(max_examples=150, deadline=None)
@given(samples())
def test_any_sequence_keeps_a_finite_estimate_and_a_positive_covariance(stream):
    f = AttitudeFilter(attitude_filter_config())
    for s in stream:
        f.update(s)
        angles, rates, covariances = present(f.posterior())
        assert all(math.isfinite(v) for v in (*angles, *rates))
        assert -math.pi <= angles[0] < math.pi and -math.pi <= angles[2] < math.pi
        for p00, p01, p11 in covariances:
            assert p00 > 0.0 and p11 > 0.0
            assert p00 * p11 - p01 * p01 >= -1e-12 * p00 * p11
    c = f.counters()
    assert c.accepted + c.dropped == len(stream)


@settings(max_examples=150, deadline=None)
@given(samples(), any_float, any_float, any_float, any_float)
def test_a_bad_value_never_changes_the_filter(stream, t, roll, pitch, rate):
    f = AttitudeFilter(attitude_filter_config())
    for s in stream:
        f.update(s)
    bad = AttitudeSample(t, roll, pitch, 0.0, rate, 0.0, 0.0)
    if all(math.isfinite(v) for v in (t, roll, pitch)) and not math.isinf(rate):
        return  # a valid sample: not this test's business
    before = (f.posterior(), f.counters().accepted)
    verdict = f.update(bad)
    assert not verdict.accepted
    assert (f.posterior(), f.counters().accepted) == before


def test_estimate_back_in_time_extrapolates_along_the_rate():
    f = AttitudeFilter(attitude_filter_config())
    f.update(AttitudeSample(1.0, 0.1, 0.0, 0.0, 0.5, 0.0, 0.0))
    est, last = present(f.estimate_at(0.9)), present(f.latest())
    assert est.age_s == pytest.approx(-0.1)
    assert est.roll == pytest.approx(last.roll - 0.1 * last.roll_rate, abs=1e-15)
    assert est.angle_var[0] > last.angle_var[0]
