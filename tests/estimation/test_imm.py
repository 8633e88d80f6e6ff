"""The target's model set (steady, and the decks): filterpy's IMM numbers, and a deck's motion
predicted better than by the constant-velocity track."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from filterpy.kalman import IMMEstimator, KalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st

from payload_ctrl.core.tracking import GRAB_ON_AHEAD_S
from payload_ctrl.estimation.imm import Mode, ModeSet, process_noise, transition
from payload_ctrl.estimation.target_track import TargetTracker
from tests.estimation.helpers import present
from tests.settings import target_track_config

CONFIG = target_track_config()


def test_one_axis_gives_filterpys_imm_numbers():
    """One axis, a fixed step: the same mixing, predictions, updates and mode probabilities as
    ``filterpy.kalman.IMMEstimator`` over filterpy ``KalmanFilter``s, to 1e-9."""
    dt, sojourn = 0.05, 2.0
    ours = CONFIG.modes()
    ours.axes = 1
    ours.floor = 0.0  # the plain IMM
    modes = ours.modes
    leave = 1.0 - math.exp(-dt / sojourn)
    n = len(modes)
    switch = np.array(
        [[1 - leave if i == j else leave / (n - 1) for j in range(n)] for i in range(n)]
    )
    rng = random.Random(5)
    z0 = 0.3
    ours.initialise([z0], [math.nan], CONFIG.initial_velocity_std_m_s**2)
    filters = []
    for mode in modes:
        kf = KalmanFilter(dim_x=4, dim_z=1)
        kf.x = np.array(ours.x[0][0])
        kf.P = np.array(ours.p[0][0])
        kf.F = np.array(transition(mode, dt))
        kf.Q = np.array(process_noise(mode, dt))
        kf.H = np.array([[1.0, 0.0, 1.0, 0.0]])
        kf.R = np.array([[ours.r_pos]])
        filters.append(kf)
    reference = IMMEstimator(filters, np.array(ours.mu), switch)
    for k in range(1, 80):
        z = z0 + 0.1 * math.sin(2 * math.pi * k * dt / 3.0) + rng.gauss(0.0, 0.005)
        ours.update(dt, [z], [math.nan])
        reference.predict()
        reference.update(np.array([z]))
        assert ours.mu == pytest.approx(list(reference.mu), abs=1e-9)
        for j, kf in enumerate(reference.filters):
            assert ours.x[j][0] == pytest.approx(list(kf.x), abs=1e-9)
            assert np.array(ours.p[j][0]) == pytest.approx(kf.P, abs=1e-9)
    position, _, position_var, _ = ours.predict(0.0)
    assert position[0] == pytest.approx(reference.x[0] + reference.x[2], abs=1e-9)
    h = np.array([1.0, 0.0, 1.0, 0.0])
    assert position_var[0] == pytest.approx(h @ reference.P @ h, abs=1e-9)


def deck(t: float) -> tuple[float, float, float]:
    """A small boat's deck point (m, NED) at ``t`` (s): heave 0.15 m and roll/pitch sway 5 and
    3 cm at a 4.5 s period (sea state 2-3), drifting 0.1 m/s north."""
    w = 2 * math.pi / 4.5
    return (
        0.1 * t + 0.05 * math.sin(w * t + 0.7),
        0.03 * math.sin(w * t + 2.0),
        0.15 * math.sin(w * t),
    )


@pytest.mark.parametrize("ahead_s", [0.1, GRAB_ON_AHEAD_S])
def test_a_decks_motion_is_predicted_better_than_by_constant_velocity(ahead_s: float) -> None:
    """20 Hz fixes with 5 mm noise and 10 % dropouts for 30 s; over the last 20 s the model
    set's prediction ``ahead_s`` ahead (the vision latency; the time the magnet takes to come
    on) errs less than the constant-velocity track's."""
    rng = random.Random(11)
    tracker = TargetTracker(target_track_config())
    cv, imm = [], []
    for k in range(600):
        t = 0.05 * k
        if rng.random() >= 0.1:
            x, y, z = deck(t)
            tracker.update(t, (x + rng.gauss(0, 0.005), y + rng.gauss(0, 0.005), z))
        if t > 10.0:
            truth = deck(t + ahead_s)
            cv.append(math.dist(present(tracker.predict(t + ahead_s)).position, truth) ** 2)
            imm.append(math.dist(present(tracker.predict_motion(t + ahead_s)).position, truth) ** 2)
    rms_cv, rms_imm = math.sqrt(sum(cv) / len(cv)), math.sqrt(sum(imm) / len(imm))
    assert rms_imm < 0.8 * rms_cv, (rms_imm, rms_cv)


def test_a_still_object_is_taken_as_steady_and_known_better_than_by_constant_velocity():
    """A still object seen at 20 Hz through a 5 mm camera for 3 s: the steady model is the
    likeliest, and the model set's position errs less than the constant-velocity filter's."""
    errors_cv, errors_imm = [], []
    for seed in range(10):
        rng = random.Random(seed)
        tracker = TargetTracker(target_track_config())
        for k in range(60):
            tracker.update(0.05 * k, tuple(rng.gauss(0.0, 0.005) for _ in range(3)))  # type: ignore[arg-type]
        errors_cv.append(math.dist(present(tracker.predict(3.0)).position, (0, 0, 0)))
        errors_imm.append(math.dist(present(tracker.predict_motion(3.0)).position, (0, 0, 0)))
        assert tracker.mode_probabilities[0] > 0.5, "steady"
    assert sum(errors_imm) < 0.7 * sum(errors_cv)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(0.01, 0.2),
            st.floats(-1.0, 1.0),
            st.floats(-1.0, 1.0),
            st.floats(-1.0, 1.0),
        ),
        min_size=1,
        max_size=30,
    ),
    st.floats(0.0, 2.0),
)
def test_the_model_set_stays_a_probability_with_positive_variances(steps, ahead_s):
    """Whatever the fixes (steps of 10-200 ms, anywhere within a metre): the mode probabilities
    sum to 1, every prediction is finite, and its variances are positive."""
    imm = CONFIG.modes()
    imm.initialise([0.0, 0.0, 0.0], [math.nan] * 3, 1.0)
    for dt, x, y, z in steps:
        imm.update(dt, [x, y, z], [math.nan] * 3)
        assert sum(imm.mu) == pytest.approx(1.0)
        assert all(0.0 <= m <= 1.0 for m in imm.mu)
    position, velocity, position_var, velocity_var = imm.predict(ahead_s)
    assert all(math.isfinite(v) for v in (*position, *velocity))
    assert all(v > 0.0 for v in (*position_var, *velocity_var))


@given(st.floats(0.5, 20.0), st.floats(0.001, 0.5))
def test_a_deck_mode_keeps_the_oscillations_energy(period_s: float, dt: float) -> None:
    """Without noise the deck model's step is a rotation in the (d, v / w) plane."""
    mode = Mode(0.0, period_s)
    f = transition(mode, dt)
    w = 2 * math.pi / period_s
    d, v = 0.1, 0.05
    d2 = f[2][2] * d + f[2][3] * v
    v2 = f[3][2] * d + f[3][3] * v
    assert d2 * d2 + (v2 / w) ** 2 == pytest.approx(d * d + (v / w) ** 2, rel=1e-9)


def test_a_first_fix_starts_every_mode_at_it():
    imm = ModeSet((Mode(0.01), Mode(0.1, 4.0)), 3, 1e-4, 1e-2, 2.0, 0.09, 0.02)
    imm.initialise([0.1, 0.2, 0.3], [math.nan] * 3, 1.0)
    position, _, position_var, _ = imm.predict(0.0)
    assert position == pytest.approx([0.1, 0.2, 0.3])
    assert position_var == pytest.approx([1e-4] * 3)
