"""Target tracker: a drifting target tracked and met; outliers and bad updates counted."""

from __future__ import annotations

import math
import random
from dataclasses import replace

import pytest

from payload_ctrl.errors import ConfigError, InvalidInputError
from payload_ctrl.estimation.gating import DropReason, ResetReason
from payload_ctrl.estimation.target_track import TargetTracker
from payload_ctrl.vectors import Vec3
from tests.estimation.helpers import present
from tests.settings import target_track_config

START: Vec3 = (-0.10, -0.05, 0.30)
VELOCITY: Vec3 = (0.30, 0.05, 0.0)  # a drift of ~0.3 m/s


def truth(t: float) -> Vec3:
    x, y, z = (p + v * t for p, v in zip(START, VELOCITY, strict=True))
    return x, y, z


def distance(a: Vec3, b: Vec3) -> float:
    return math.dist(a, b)


def feed(tracker: TargetTracker, seed: int, until_s: float, rate_hz: float = 30.0) -> int:
    """Noisy positions (5 mm) with 2 % outliers (20 cm); returns how many outliers were sent."""
    rng = random.Random(seed)
    outliers = 0
    for k in range(round(until_s * rate_hz)):
        t = k / rate_hz
        x, y, z = (c + rng.gauss(0.0, 0.005) for c in truth(t))
        if k > 10 and rng.random() < 0.02:
            x += 0.2
            outliers += 1
        tracker.update(t, (x, y, z))
    return outliers


def test_drifting_target_is_tracked_and_outliers_are_counted():
    tracker = TargetTracker(target_track_config())
    outliers = feed(tracker, seed=3, until_s=3.0)
    c = tracker.counters()
    assert c.outlier == outliers > 0
    est = present(tracker.predict(3.0))
    assert distance(est.position, truth(3.0)) < 0.01
    assert distance(est.velocity, VELOCITY) < 0.05
    ahead = present(tracker.predict(3.5))  # half a second ahead
    assert distance(ahead.position, truth(3.5)) < 0.02
    assert ahead.position_var[0] > est.position_var[0]
    assert ahead.age_s == pytest.approx(3.5 - present(tracker.last_update_time_s))


def test_intercept_meets_a_target_drifting_at_0_3_m_s_within_2_cm():
    tracker = TargetTracker(target_track_config())
    feed(tracker, seed=4, until_s=1.0)
    now = 1.0
    arm_at: Vec3 = (0.3, 0.05, 0.2)

    def travel_time_s(p: Vec3) -> float:
        # Settling time plus the distance at the arm's tip speed (0.5 m/s).
        return 0.15 + distance(arm_at, p) / 0.5

    hit = present(tracker.intercept(now, travel_time_s))
    assert hit.converged
    assert hit.time_s == pytest.approx(now + travel_time_s(hit.position), abs=1e-3)
    assert distance(hit.position, truth(hit.time_s)) < 0.02
    # Aiming where the target is now would miss by the drift during the travel.
    assert distance(truth(now), truth(hit.time_s)) > 0.05


def test_intercept_converges_fast_when_the_target_is_nearly_as_fast_as_the_arm():
    tracker = TargetTracker(target_track_config())
    for k in range(20):
        tracker.update(0.05 * k, (0.4 * 0.05 * k, 0.0, 0.0))  # receding at 0.4 m/s

    def travel_time_s(p: Vec3) -> float:
        return math.hypot(*p) / 0.5  # arm at the origin, 0.5 m/s: speed ratio 0.8

    hit = present(tracker.intercept(0.95, travel_time_s, max_iterations=8, tolerance_s=1e-6))
    assert hit.converged and hit.iterations <= 6
    # Met where 0.38 + 0.4 tau = 0.5 tau: tau = 3.8 s (plain fixed-point steps need ~60).
    assert hit.time_s - 0.95 == pytest.approx(3.8, abs=1e-3)


def test_intercept_reports_a_target_the_arm_cannot_catch():
    tracker = TargetTracker(target_track_config())
    for k in range(20):
        tracker.update(0.05 * k, (2.0 * 0.05 * k, 0.0, 0.0))  # running away at 2 m/s
    hit = present(tracker.intercept(1.0, lambda p: math.hypot(*p) / 0.5, max_iterations=6))
    assert not hit.converged and hit.iterations == 6
    unreachable = present(tracker.intercept(1.0, lambda p: math.inf))
    assert not unreachable.converged and math.isinf(unreachable.travel_time_s)


def test_nothing_to_predict_or_meet_before_the_first_update():
    tracker = TargetTracker(target_track_config())
    assert tracker.predict(1.0) is None
    assert tracker.intercept(1.0, lambda p: 0.5) is None
    with pytest.raises(InvalidInputError):
        tracker.predict(math.nan)
    with pytest.raises(InvalidInputError):
        tracker.intercept(1.0, lambda p: 0.5, max_iterations=0)


def test_sent_velocity_is_used():
    with_velocity, without = (
        TargetTracker(target_track_config()),
        TargetTracker(target_track_config()),
    )
    for k in range(3):
        t = 0.1 * k
        with_velocity.update(t, truth(t), VELOCITY)
        without.update(t, truth(t))
    v_with = present(with_velocity.predict(0.2)).velocity
    v_without = present(without.predict(0.2)).velocity
    assert distance(v_with, VELOCITY) < distance(v_without, VELOCITY)
    assert distance(v_with, VELOCITY) < 0.02


@pytest.mark.parametrize(
    ("time_s", "position", "velocity", "reason"),
    [
        (1.0, (math.nan, 0.0, 0.0), (math.nan,) * 3, DropReason.NOT_FINITE),
        (math.inf, (0.0, 0.0, 0.0), (math.nan,) * 3, DropReason.NOT_FINITE),
        (1.0, (0.0, 0.0, 0.0), (math.inf, 0.0, 0.0), DropReason.NOT_FINITE),
        (-1.0, (0.0, 0.0, 0.0), (math.nan,) * 3, DropReason.OUT_OF_RANGE),
        (0.5, (0.0, 0.0, 0.0), (math.nan,) * 3, DropReason.DUPLICATE),
        (0.4, (0.0, 0.0, 0.0), (math.nan,) * 3, DropReason.OUT_OF_ORDER),
        (0.55, (0.0, 0.5, 0.0), (math.nan,) * 3, DropReason.OUTLIER),
    ],
)
def test_bad_updates_are_dropped_and_change_nothing(time_s, position, velocity, reason):
    tracker = TargetTracker(target_track_config())
    tracker.update(0.5, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    before = tracker.posterior()
    v = tracker.update(time_s, position, velocity)
    assert v.drop is reason and not v.accepted
    assert tracker.posterior() == before
    assert tracker.counters().dropped == 1


def test_a_moved_target_restarts_the_track_after_a_run_of_outliers():
    tracker = TargetTracker(target_track_config(max_consecutive_outliers=3))
    for k in range(10):
        tracker.update(0.05 * k, (0.0, 0.0, 0.0))
    verdicts = [tracker.update(0.5 + 0.05 * k, (0.4, 0.0, 0.0)) for k in range(4)]
    assert [v.drop for v in verdicts[:3]] == [DropReason.OUTLIER] * 3
    assert verdicts[3].reset is ResetReason.OUTLIER_RUN
    assert present(tracker.predict(0.65)).position[0] == pytest.approx(0.4)
    tracker.reset()
    assert tracker.predict(1.0) is None


@pytest.mark.parametrize("change", [{"position_std_m": 0.0}, {"accel_std_m_s2": math.inf}])
def test_bad_tracker_config_is_refused(change):
    with pytest.raises(ConfigError):
        replace(target_track_config(), **change)
