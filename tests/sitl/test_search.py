"""The companion's search for an object the camera has not seen from the grab waypoint
(``sitl_scripts.search``): the expanding square's shape, its corner-to-corner flight, the
steering's track of an object seen in passing, and captures whose GNSS error hid the object
from the waypoint."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sitl_scripts.capture_scenario import ARRIVED_M, CaptureCondition, capture_grab
from sitl_scripts.search import COVERAGE, ExpandingSquare, corner, track_spacing
from sitl_scripts.steering import REACQUIRED_S, OuterLoop, Steering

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
def test_every_point_within_three_spacings_passes_within_the_view_in_13_legs(
    north: float, east: float, view: float
):
    """A camera that sees ``view`` (m) around the vehicle, the tracks ``track_spacing(view)``
    apart: any object within three spacings of the datum (a GNSS error of that size) passes
    within its view in thirteen legs (within 0.6 spacing)."""
    spacing = track_spacing(view)
    point = (DATUM[0] + north * spacing, DATUM[1] + east * spacing)
    corners = [corner(DATUM, spacing, n)[:2] for n in range(14)]
    nearest = min(_to_segment(point, a, b) for a, b in itertools.pairwise(corners))
    assert nearest <= 0.6 * spacing
    assert 0.6 * 2.0 / COVERAGE < 1.0, "so within the view"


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
    ],
)
def test_a_drifting_object_the_gnss_error_hid_is_found_and_grabbed(seed: int, why: str):
    """Two seeds of the drifting row whose objects a search about the waypoint alone never
    found in the mission's window."""
    found = capture_grab(seed, True, CaptureCondition(target="drift"))
    assert found.captured, (why, found)
