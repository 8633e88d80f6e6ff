"""The companion's search for an object the camera has not seen from the grab waypoint
(``sitl_scripts.search``): the expanding square's shape, its corner-to-corner flight, and a
capture whose GNSS error hid the object from the waypoint."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sitl_scripts.capture_scenario import ARRIVED_M, CaptureCondition, capture_grab
from sitl_scripts.search import ExpandingSquare, corner

DATUM = (10.0, -5.0, -3.0)


def _to_segment(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    ax, ay = b[0] - a[0], b[1] - a[1]
    k = max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / (ax * ax + ay * ay)))
    return math.hypot(p[0] - a[0] - k * ax, p[1] - a[1] - k * ay)


def test_the_legs_are_one_one_two_two_spacings_each_turned_right():
    got = [corner(DATUM, 2.0, n)[:2] for n in range(7)]
    assert got == [(10, -5), (12, -5), (12, -3), (8, -3), (8, -7), (14, -7), (14, -1)]
    assert corner(DATUM, 2.0, 5)[2] == DATUM[2]  # at the waypoint's height


@given(
    st.floats(-3.0, 3.0),
    st.floats(-3.0, 3.0),
    st.floats(0.5, 5.0),
)
def test_every_point_within_three_spacings_passes_within_one_of_the_first_12_legs(
    north: float, east: float, spacing: float
):
    """A camera that sees a track spacing around the vehicle sees any object within three
    spacings of the datum (a GNSS error of that size) in twelve legs."""
    point = (DATUM[0] + north * spacing, DATUM[1] + east * spacing)
    corners = [corner(DATUM, spacing, n)[:2] for n in range(13)]
    nearest = min(_to_segment(point, a, b) for a, b in itertools.pairwise(corners))
    assert nearest <= spacing * (1.0 + 1e-9)


def test_the_square_turns_to_the_next_corner_once_the_vehicle_is_at_this_one():
    square = ExpandingSquare(DATUM, 2.0, ARRIVED_M)
    assert square.setpoint(DATUM) == corner(DATUM, 2.0, 1)
    assert square.setpoint((11.0, -5.0, -3.0)) == corner(DATUM, 2.0, 1)  # on the way
    assert square.setpoint((11.8, -5.1, -3.0)) == corner(DATUM, 2.0, 2)  # there: on
    with pytest.raises(ValueError, match="spacing"):
        ExpandingSquare(DATUM, math.nan, ARRIVED_M)


def test_an_object_the_gnss_error_hid_from_the_waypoint_is_found_and_grabbed():
    """Seed 9300007: the hover's GNSS error keeps the object out of the camera's view from the
    grab waypoint; without the search a steered mission never sees it."""
    condition = CaptureCondition()
    unsearched = capture_grab(9300007, True, condition, search_after_s=math.inf)
    assert unsearched.sightings == 0 and not unsearched.captured
    searched = capture_grab(9300007, True, condition)
    assert searched.sightings > 0
    assert searched.captured, searched
