"""The seeded grab of a capture mission: deterministic, and closer than the thesis's one move."""

from __future__ import annotations

import math

from payload_ctrl.core.tracking import GRAB_ON_TARGET_WAIT_S
from sitl_scripts.capture_scenario import capture_grab
from tests.settings import controller_settings


def test_a_seed_gives_the_same_grab_twice():
    assert capture_grab(5, compensate=True) == capture_grab(5, compensate=True)


def test_the_hold_grabs_closer_than_one_level_flight_move():
    seeds = range(6)
    ours = [capture_grab(s, compensate=True) for s in seeds]
    thesis = [capture_grab(s, compensate=False) for s in seeds]
    grabbed = [r for r in ours if math.isfinite(r.distance_m)]
    assert len(grabbed) >= 3
    # the grab waits (1 s mission hold + on target + the EPM's 1 s), at most the wait more for
    # each attempt (one more after each FAILED), and after each MISSED the release and as long
    # as the EPM's duty limiter can hold the next grab
    budget = controller_settings().magnet_budget_wait_s
    assert all(
        2.0 <= r.arrival_to_grab_s <= 2.1 + r.attempts * GRAB_ON_TARGET_WAIT_S + r.missed * budget
        for r in grabbed
    )
    assert all(r.distance_m < 0.025 for r in grabbed)
    thesis_hits = [r.distance_m for r in thesis if math.isfinite(r.distance_m)]
    # its grab, refused BUSY while its one move runs, is asked again and made: a miss is
    # measured, not a grab that never came
    assert len(thesis_hits) == len(thesis)
    assert sum(r.captured for r in ours) > sum(r.captured for r in thesis)
    assert max(r.distance_m for r in grabbed) < min(thesis_hits, default=1.0)
