"""Dryden turbulence against MIL-F-8785C's formulas: intensities, scale lengths, and the
variance and autocorrelation of the gusts the filters make."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from sitl_scripts.dryden import (
    DrydenGusts,
    FirstOrderGust,
    SecondOrderGust,
    intensities,
    scale_lengths,
)


def test_the_low_altitude_intensities_and_scale_lengths_are_the_handbooks():
    h_ft = 100.0
    su, sv, sw = intensities(h_ft * 0.3048, 10.0)
    assert sw == pytest.approx(1.0)  # 0.1 W20
    assert su == sv == pytest.approx(1.0 / (0.177 + 0.000823 * h_ft) ** 0.4)
    lu, lv, lw = scale_lengths(h_ft * 0.3048)
    assert lu == lv == pytest.approx(h_ft / (0.177 + 0.000823 * h_ft) ** 1.2 * 0.3048)
    assert lw == pytest.approx(h_ft * 0.3048)
    assert scale_lengths(0.5) == scale_lengths(10.0 * 0.3048)  # the model's 10 ft floor


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_a_bad_height_or_wind_is_refused(bad):
    with pytest.raises(ValueError):
        intensities(bad, 5.0)
    with pytest.raises(ValueError):
        intensities(5.0, bad)
    with pytest.raises(ValueError):
        DrydenGusts(bad)


def _autocorrelation(x: np.ndarray, lags: list[int]) -> list[float]:
    x = x - x.mean()
    return [float(np.mean(x[: len(x) - k] * x[k:])) for k in lags]


@pytest.mark.parametrize("dt", [0.05, 0.25])
def test_the_u_gust_has_the_spectrums_variance_and_exponential_correlation(dt):
    sigma, t_c = 1.5, 2.0
    gust = FirstOrderGust(sigma, t_c, random.Random(4))
    x = np.array([gust.step(dt) for _ in range(int(4000 * t_c / dt))])
    assert x.var() == pytest.approx(sigma**2, rel=0.06)
    lags = [round(tau / dt) for tau in (0.5 * t_c, t_c, 2.0 * t_c)]
    for k, r in zip(lags, _autocorrelation(x, lags), strict=True):
        assert r == pytest.approx(sigma**2 * math.exp(-k * dt / t_c), abs=0.06 * sigma**2)


@pytest.mark.parametrize("dt", [0.05, 0.25])
def test_the_v_and_w_gusts_have_the_spectrums_variance_and_correlation(dt):
    sigma, t_c = 0.8, 1.0
    gust = SecondOrderGust(sigma, t_c, random.Random(5))
    x = np.array([gust.step(dt) for _ in range(int(4000 * t_c / dt))])
    assert x.var() == pytest.approx(sigma**2, rel=0.06)
    # R(tau) = sigma^2 exp(-tau/T) (1 - tau / 2T): it crosses zero at tau = 2T
    lags = [round(tau / dt) for tau in (0.4 * t_c, t_c, 2.0 * t_c, 3.0 * t_c)]
    for k, r in zip(lags, _autocorrelation(x, lags), strict=True):
        tau = k * dt
        want = sigma**2 * math.exp(-tau / t_c) * (1.0 - tau / (2.0 * t_c))
        assert r == pytest.approx(want, abs=0.06 * sigma**2)


def test_the_gusts_are_seeded_and_the_vertical_is_the_handbooks_share():
    a = DrydenGusts(1.0, 3.0, 4.0, seed=2)
    b = DrydenGusts(1.0, 3.0, 4.0, seed=2)
    assert [a.step(0.01) for _ in range(50)] == [b.step(0.01) for _ in range(50)]
    su, _, sw = intensities(3.0, 1.0)
    assert a.w.sigma_m_s == pytest.approx(sw / su)
    lu, _, lw = scale_lengths(3.0)
    assert a.u.time_constant_s == pytest.approx(lu / 4.0)
    assert a.w.time_constant_s == pytest.approx(lw / 4.0)
