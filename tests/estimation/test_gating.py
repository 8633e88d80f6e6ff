"""The gate thresholds and the time-order rules."""

from __future__ import annotations

import math

import pytest
from scipy.stats import chi2

from payload_ctrl.errors import ConfigError
from payload_ctrl.estimation.gating import (
    Counters,
    DropReason,
    ResetReason,
    SequencingConfig,
    chi2_quantile,
    classify_time,
)


@pytest.mark.parametrize("p", [0.5, 0.95, 0.99, 0.9999, 1 - 1e-9])
@pytest.mark.parametrize("dof", [1, 2])
def test_chi2_quantile_is_scipys(p: float, dof: int):
    assert chi2_quantile(p, dof) == pytest.approx(chi2.ppf(p, dof), rel=1e-9)


@pytest.mark.parametrize(("p", "dof"), [(0.0, 1), (1.0, 2), (math.nan, 1), (0.9, 3)])
def test_chi2_quantile_refuses_what_it_cannot_give(p: float, dof: int):
    with pytest.raises(ConfigError):
        chi2_quantile(p, dof)


RULES = SequencingConfig(max_gap_s=0.5, max_backward_jump_s=1.0)


@pytest.mark.parametrize(
    ("t", "last", "expected"),
    [
        (5.0, None, ResetReason.FIRST_SAMPLE),
        (5.01, 5.0, None),
        (5.5, 5.0, None),
        (5.51, 5.0, ResetReason.TIME_GAP),
        (5.0, 5.0, DropReason.DUPLICATE),
        (4.99, 5.0, DropReason.OUT_OF_ORDER),
        (4.0, 5.0, DropReason.OUT_OF_ORDER),
        (3.99, 5.0, ResetReason.CLOCK_JUMP_BACK),
    ],
)
def test_classify_time(t, last, expected):
    assert classify_time(t, last, RULES) is expected


def test_counter_snapshot_is_frozen_and_sums_the_drops():
    counters = Counters()
    counters.drops[DropReason.OUTLIER] += 2
    counters.drops[DropReason.NOT_FINITE] += 1
    counters.accepted += 5
    snap = counters.snapshot()
    counters.accepted += 1
    assert (snap.accepted, snap.outlier, snap.not_finite, snap.dropped) == (5, 2, 1, 3)
    with pytest.raises(AttributeError):
        snap.accepted = 0  # type: ignore[misc]
