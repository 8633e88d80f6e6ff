"""The seeded grab of a capture mission: deterministic, and better than the thesis's one move."""

from __future__ import annotations

import math

from sitl_scripts.capture_scenario import capture_grab


def test_a_seed_gives_the_same_grab_twice():
    assert capture_grab(5, compensate=True) == capture_grab(5, compensate=True)


def test_the_hold_grabs_closer_than_one_level_flight_move():
    seeds = range(3)
    ours = [capture_grab(s, compensate=True) for s in seeds]
    thesis = [capture_grab(s, compensate=False) for s in seeds]
    assert all(math.isfinite(r.distance_m) for r in ours), "the magnet came on every time"
    assert all(abs(r.arrival_to_grab_s - 2.0) < 0.1 for r in ours)  # 1 s hold + the EPM's 1 s
    mean_ours = sum(r.distance_m for r in ours) / len(ours)
    mean_thesis = sum(min(r.distance_m, 0.5) for r in thesis) / len(thesis)  # never grabbed: 0.5 m
    assert mean_ours < 0.06
    assert mean_ours < mean_thesis
