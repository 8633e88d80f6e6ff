"""The companion's search for an object the camera has not seen from the grab waypoint
(``sitl_scripts.search``): the expanding square's shape, its corner-to-corner flight, the
steering's track of an object seen in passing, and captures whose GNSS error hid the object
from the waypoint."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sitl_scripts.capture_scenario import CaptureCondition, capture_grab
from sitl_scripts.search import (
    COVERAGE,
    SEARCH_SPEED_M_S,
    START_SPACINGS,
    TURN_ACCEL_M_S2,
    Spiral,
    track_spacing,
)
from sitl_scripts.steering import REACQUIRED_S, OuterLoop, Steering

DATUM = (10.0, -5.0, -3.0)


def _way(spiral: Spiral, turns: float) -> list[tuple[float, float]]:
    """The spiral's way over its first ``turns``, 2 cm apart or closer (north, east m)."""
    steps = int(turns * 2.0 * math.pi * spiral.radius_m(turns * 2.0 * math.pi) / 0.02)
    return [spiral.point(turns * 2.0 * math.pi * k / steps)[:2] for k in range(steps + 1)]


def test_the_spiral_grows_one_spacing_a_turn_from_north_of_the_datum():
    spiral = Spiral(DATUM, 3.0)
    assert spiral.point(0.0) == (DATUM[0] + 3.0 * START_SPACINGS, DATUM[1], DATUM[2])
    for turned in (0.0, 1.0, 7.5):
        grown = spiral.radius_m(turned + 2.0 * math.pi) - spiral.radius_m(turned)
        assert grown == pytest.approx(3.0)
    assert spiral.point(math.pi / 2)[1] > DATUM[1], "north, then east: the right hand"
    with pytest.raises(ValueError, match="spacing"):
        Spiral(DATUM, math.nan)
    with pytest.raises(ValueError, match="speed"):
        Spiral(DATUM, 3.0, speed_m_s=0.0)


@given(st.floats(0.0, 2.0 * math.pi), st.floats(0.0, 3.0), st.floats(0.5, 5.0))
def test_every_point_within_three_spacings_passes_within_half_a_spacing_in_four_turns(
    bearing: float, spacings: float, view: float
):
    """A camera that sees ``view`` (m) around the vehicle, the turns ``track_spacing(view)``
    apart: any object within three spacings of the datum (a GNSS error of that size) passes
    within half a spacing of the way (within the view) in four turns."""
    spacing = track_spacing(view)
    spiral = Spiral(DATUM, spacing)
    r = spacings * spacing
    point = (DATUM[0] + r * math.cos(bearing), DATUM[1] + r * math.sin(bearing))
    nearest = min(math.dist(point, p) for p in _way(spiral, 4.0))
    assert nearest <= 0.5 * spacing + 0.02
    assert 0.5 * 2.0 / COVERAGE < 1.0, "so within the view"


def test_the_spiral_asks_for_its_turn_and_waits_for_a_vehicle_left_behind():
    spiral = Spiral(DATUM, 3.0)
    for k in range(100):  # a vehicle on the spiral's point: it runs on
        t = 0.02 * k
        position, velocity, accel = spiral.setpoint(t, spiral.point(spiral.turned_rad))
    speed = math.hypot(velocity[0], velocity[1])
    assert speed == pytest.approx(
        min(SEARCH_SPEED_M_S, math.sqrt(TURN_ACCEL_M_S2 * spiral.radius_m(spiral.turned_rad))),
        rel=0.01,
    )
    assert abs(velocity[0] * accel[0] + velocity[1] * accel[1]) < 1e-9, "square to the way"
    inward = (DATUM[0] - position[0]) * accel[0] + (DATUM[1] - position[1]) * accel[1]
    assert inward > 0.0, "toward the datum"
    assert math.hypot(accel[0], accel[1]) <= TURN_ACCEL_M_S2 * 1.2
    turned = spiral.turned_rad
    for k in range(100, 200):  # the vehicle stays at the datum: the point waits for it
        spiral.setpoint(0.02 * k, DATUM)
    assert spiral.turned_rad > turned
    for k in range(200, 2000):  # ...two leads ahead, no farther
        spiral.setpoint(0.02 * k, DATUM)
    ahead = math.dist(spiral.point(spiral.turned_rad)[:2], DATUM[:2])
    assert 1.9 * spiral.lead_m < ahead <= 2.0 * spiral.lead_m


def test_an_object_the_gnss_error_hid_from_the_waypoint_is_found_and_grabbed():
    """Seed 9300007: the hover's GNSS error keeps the object out of the camera's view from the
    grab waypoint; without the search a steered mission never sees it."""
    condition = CaptureCondition()
    unsearched = capture_grab(9300007, True, condition, search_after_s=math.inf)
    assert unsearched.sightings == 0 and not unsearched.captured
    searched = capture_grab(9300007, True, condition)
    assert searched.sightings > 0
    assert searched.captured, searched


def test_an_object_first_seen_from_a_searching_vehicle_is_taken_for_still():
    """The search flies at metres a second: the object's velocity starts from still, not from
    the vehicle's (which sent the target after the vehicle at 4 m/s)."""
    steer = Steering((0.0, 0.0, 0.2), loop=OuterLoop(0.0, 0.0, 0.0))
    for k in range(4):  # a still object at (5, 1), the vehicle passing east of it at 4 m/s
        t = k * 0.05
        vehicle = (4.0 + 4.0 * t, 0.0, -0.5)
        steer.on_position(t, vehicle, (4.0, 0.0, 0.0))
        steer.on_fix(t, (5.0, 1.0, 0.0))
    target = steer.setpoint(0.15)
    assert target is not None
    (n, e, _), (vn, ve, _), _ = target
    assert (n, e) == pytest.approx((5.0, 1.0), abs=0.01)
    assert math.hypot(vn, ve) < 0.05


def test_an_object_seen_again_after_a_long_gap_starts_its_relative_track_again():
    """Seen, then lost for 9 s while the vehicle flew on at 3 m/s, then seen again: the relative
    position restarts from the new fix (predicted over the gap with the vehicle's velocity at
    its end, it was off by the whole flight, and the velocity learnt from it 40 m/s)."""
    steer = Steering((0.0, 0.0, 0.2), loop=OuterLoop(0.0, 0.0, 0.0))
    for k in range(5):
        t = k * 0.05
        steer.on_position(t, (0.0, 0.0, -0.5), (0.0, 0.0, 0.0))
        steer.on_fix(t, (1.0, 0.0, 0.0))
    t = 0.2 + REACQUIRED_S + 8.0
    steer.on_position(t, (-10.0, 5.0, -0.5), (3.0, 0.0, 0.0))
    steer.on_fix(t, (1.2, 0.1, 0.0))  # the object, having drifted 0.2 m
    target = steer.setpoint(t)
    assert target is not None
    (n, e, _), (vn, ve, _), _ = target
    assert (n, e) == pytest.approx((1.2, 0.1), abs=0.01)
    assert math.hypot(vn, ve) < 0.1


@pytest.mark.parametrize(
    ("seed", "why"),
    [
        (8100056, "the search began only once the hold had closed within 0.3 m, 4 s late"),
        (8200067, "seen in passing, lost at the last target, and found again about it"),
        (9600003, "drifting away from the datum: the expanding square fell behind it"),
    ],
)
def test_a_drifting_object_the_gnss_error_hid_is_found_and_grabbed(seed: int, why: str):
    """Two seeds of the drifting row whose objects a search about the waypoint alone never
    found in the mission's window."""
    found = capture_grab(seed, True, CaptureCondition(target="drift"))
    assert found.captured, (why, found)
