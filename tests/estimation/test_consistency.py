"""The track's covariance scaled by what its innovations bear out: honest for the camera seen."""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given
from hypothesis import strategies as st

from payload_ctrl.errors import ConfigError
from payload_ctrl.estimation.consistency import InnovationWindow, chi2_quantile_wh
from payload_ctrl.estimation.target_track import TargetTracker
from tests.estimation.helpers import present
from tests.settings import target_track_config


@pytest.mark.parametrize(
    ("p", "dof", "exact"),
    [(0.05, 60, 43.188), (0.95, 10, 18.307), (0.05, 120, 95.705), (0.5, 6, 5.348)],
)
def test_the_chi_square_quantile_is_within_one_percent_of_the_tables(p, dof, exact):
    assert chi2_quantile_wh(p, dof) == pytest.approx(exact, rel=0.01)


@given(st.floats(0.01, 0.99), st.integers(1, 500), st.floats(0.0, 0.009))
def test_the_chi_square_quantile_rises_with_the_probability(p, dof, more):
    assert chi2_quantile_wh(p, dof) <= chi2_quantile_wh(min(0.999, p + more), dof) + 1e-12


def test_bad_window_settings_are_refused():
    with pytest.raises(ConfigError):
        InnovationWindow(size=0)
    with pytest.raises(ConfigError):
        InnovationWindow(confidence=1.0)
    with pytest.raises(ConfigError):
        chi2_quantile_wh(0.5, 0)


def test_too_few_innovations_leave_the_models_covariance_as_it_is():
    window = InnovationWindow()
    window.add(0.01, 3)
    assert window.scale() == 1.0
    window.add(math.nan, 3)  # not finite: not evidence
    window.add(0.01, 3)
    assert window.scale() < 1.0
    window.clear()
    assert window.scale() == 1.0


@given(st.floats(0.1, 10.0))
def test_the_scale_bounds_the_mean_nis_from_above(true_scale: float) -> None:
    """Innovations whose NIS has mean ``true_scale`` (chi-square draws, one per component):
    the 95 % upper bound is at least the mean seen, and near it over a full window."""
    rng = random.Random(7)
    window = InnovationWindow(size=40)
    total = 0.0
    for _ in range(40):
        nis = sum(true_scale * rng.gauss(0.0, 1.0) ** 2 for _ in range(3))
        window.add(nis, 3)
        total += nis
    mean = total / 120
    assert mean <= window.scale() <= 1.5 * mean


@pytest.mark.parametrize("noise_m", [0.002, 0.005, 0.010, 0.015])
def test_a_still_objects_scaled_variance_covers_its_real_error(noise_m: float) -> None:
    """A still object seen at 20 Hz through a camera of ``noise_m`` (the tuning says 10 mm): over
    many tracks the position error squared, divided by the scaled variance, averages no more
    than 1 per axis (honest or cautious), and not below 0.3 (not uselessly cautious)."""
    ratios = []
    for seed in range(20):
        rng = random.Random(seed)
        tracker = TargetTracker(target_track_config())
        for k in range(40):
            seen = tuple(rng.gauss(0.0, noise_m) for _ in range(3))
            tracker.update(0.05 * k, (seen[0], seen[1], seen[2]))
        at = present(tracker.predict(2.0))
        for axis in range(3):
            ratios.append(at.position[axis] ** 2 / (at.position_var[axis] * at.noise_scale))
    nees = sum(ratios) / len(ratios)
    assert 0.3 < nees <= 1.0, nees
