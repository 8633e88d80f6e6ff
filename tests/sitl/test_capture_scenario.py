"""The seeded grab of a capture mission on the physical vehicle: deterministic, closer than the
thesis's one move, no attitude-filter restart, and conditions that make no sense refused."""

from __future__ import annotations

import math
from functools import partial

import pytest

from mcu_emulator.epm import Epm
from payload_ctrl.board.protocol import MagnetReport
from payload_ctrl.core.tracking import GRAB_ON_TARGET_WAIT_S
from sitl_scripts.capture_scenario import CAPTURE_RADIUS_M, CaptureCondition, capture_grab, taken
from sitl_scripts.mission_plan import GRAB_SETTLE_S
from tests.settings import controller_settings

GENTLE = CaptureCondition(wind_m_s=2.0, turbulence="light", source="rtk")
"""A breeze in light turbulence over RTK, the hover steered: a hover the arm's reach covers."""


def test_a_seed_gives_the_same_grab_twice():
    assert capture_grab(5, True, GENTLE) == capture_grab(5, True, GENTLE)


def test_the_hold_grabs_closer_than_one_level_flight_move_with_no_filter_restart():
    seeds = range(3)
    ours = [capture_grab(s, True, GENTLE) for s in seeds]
    thesis = [capture_grab(s, False, GENTLE) for s in seeds]
    assert all(r.captured for r in ours)
    assert all(r.sightings > 20 * GRAB_SETTLE_S for r in ours), "the camera saw each object"
    # the grab waits (the mission's settle hold + on target + the EPM's 1 s), at most the wait
    # more for each attempt (one more after each FAILED), and after each MISSED the release and as
    # long as the EPM's duty limiter can hold the next grab
    budget = controller_settings().magnet_budget_wait_s
    assert all(
        GRAB_SETTLE_S + 1.0
        <= r.arrival_to_grab_s
        <= GRAB_SETTLE_S + 1.1 + r.attempts * GRAB_ON_TARGET_WAIT_S + r.missed * budget
        for r in ours
    )
    assert all(r.distance_m < 0.015 for r in ours)
    # its grab, refused BUSY while its one move runs, is asked again and made: a miss is
    # measured, not a grab that never came
    assert all(math.isfinite(r.distance_m) for r in thesis)
    assert sum(r.captured for r in ours) > sum(r.captured for r in thesis)
    assert max(r.distance_m for r in ours) < min(r.distance_m for r in thesis)
    # the shaped attitude is one the arm's attitude filter follows: no restart in the flight
    assert all(r.attitude_restarts == 0 for r in ours + thesis)


@pytest.mark.parametrize(
    "bad",
    [
        {"turbulence": "severe"},
        {"source": "baro"},
        {"target": "buoy"},
        {"autopilot": "inav"},
        {"wind_m_s": -1.0},
        {"latency_s": math.nan},
        {"vision_frame": "body"},
    ],
)
def test_a_condition_that_makes_no_sense_is_refused(bad):
    with pytest.raises(ValueError):
        CaptureCondition(**bad)


def test_a_vehicle_following_a_heaving_deck_is_never_landed_by_the_ground_below_it():
    deck = CaptureCondition(target="deck", source="rtk")
    figures = capture_grab(9287795, True, deck)
    assert figures.attitude_restarts == 0  # landing on the model's ground reset the attitude
    assert math.isfinite(figures.hover_error_m)


def test_the_simulated_magnet_takes_the_object_only_while_on_and_near_and_holds_it_until_off():
    """The simulation's truth (not the controller's): an EPM that is ON takes the object the
    first moment it is within the capture radius, holds it wherever the magnet goes after, and
    lets it go once a release has demagnetised it; magnetising, it takes nothing."""
    epm = Epm()
    held: float | None = None
    steps = [  # the magnet's state, its distance from the object (m), held after (m or None)
        (MagnetReport.OFF, 0.0, None),
        (MagnetReport.MAGNETISING, 0.005, None),
        (MagnetReport.ON, CAPTURE_RADIUS_M + 0.002, None),
        (MagnetReport.ON, 0.012, 0.012),
        (MagnetReport.ON, 0.300, 0.012),  # carried: the object hangs on the magnet
        (MagnetReport.DEMAGNETISING, 0.300, 0.012),
        (MagnetReport.OFF, 0.0, None),
    ]
    for state, distance, after in steps:
        epm.state = state
        held = taken(epm, held, partial(float, distance), CAPTURE_RADIUS_M)
        assert held == after, (state, distance)
