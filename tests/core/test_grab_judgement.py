"""A grab on a tracked target is answered done only when the arm's own estimate, with its
uncertainty, puts the magnet on the object while it is on; otherwise MISSED when the grab's
wait ends (a mission would fly on believing it holds the object)."""

from __future__ import annotations

import math
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from payload_ctrl.core.events import (
    MagnetAction,
    MagnetRequest,
    MagnetState,
    Refusal,
    RequestState,
    TargetFrame,
    TargetUpdate,
)
from payload_ctrl.core.grab import (
    GRAB_CAPTURE_RADIUS_M,
    GRAB_CONFIDENCE,
    capture_probability,
    estimate_error_m,
)
from tests.core.helpers import GCS, Run, status

TARGET = (0.10, 0.05, 0.24)
"""A still object in the level frame (m), well inside the arm's reach."""


def _mm(text: str) -> float:
    """The miss (mm) a grab's answer gives (DONE: where it was judged on; MISSED: its best)."""
    found = re.search(r"(?:, on, came|was at best) (\d+) mm", text)
    assert found is not None, text
    return float(found[1])


def _seen(k: int, noise_m: float, offset_m: float) -> tuple[float, float, float]:
    """The ``k``-th vision fix: the object moved ``offset_m`` along y, with a noise of
    ``noise_m`` that alternates sign per fix and axis (its mean is the object: only the spread
    the track sees changes)."""
    sign = 1.0 if k % 2 else -1.0
    x, y, z = TARGET
    return (x + sign * noise_m, y + offset_m - sign * noise_m, z + sign * noise_m)


def grab(noise_m: float, offset_m: float, seen_for_s: float = math.inf) -> Run:
    """A grab (request 2) in an intercept of ``TARGET`` seen with ``noise_m``: the board follows
    the goals until the magnet is commanded, then stays where it is while the object is seen
    ``offset_m`` (m, along y) away for ``seen_for_s`` (s) more (then no longer seen), and
    reports the magnet ON a second after the command."""
    run = Run().booted()
    run.level_flight()
    commanded_at: float | None = None
    k = 0
    for i in range(600):  # 6 s at 100 Hz: attitude each step, vision and board at 20 Hz
        if i % 5 == 0:
            on = commanded_at is not None
            if commanded_at is None or run.now - commanded_at < seen_for_s:
                fix = _seen(k, noise_m, offset_m if on else 0.0)
                run.send(TargetUpdate(GCS, TargetFrame.LEVEL, fix, run.now - 90.0))
                k += 1
            if run.commands() and commanded_at is None:
                run.send(status(run.commands()[-1].joints_rad))
            elif commanded_at is not None and run.board is not None:
                late = run.now - commanded_at > 1.0
                magnet = MagnetState.ON if late else MagnetState.MAGNETISING
                run.send(status(run.board.joints_rad, magnet=magnet))
        if i == 100:
            run.send(MagnetRequest(2, GCS, MagnetAction.GRAB))
        run.attitude()
        if commanded_at is None and run.magnet_commands():
            commanded_at = run.now
        if run.updates(2) and run.last_state(2) is not RequestState.IN_PROGRESS:
            break
    assert commanded_at is not None, "the arm was on the target and magnetised"
    return run


def test_a_grab_on_a_well_seen_object_is_done():
    run = grab(noise_m=0.002, offset_m=0.005)
    final = run.updates(2)[-1]
    assert final.state is RequestState.DONE, final.text
    assert final.text.startswith("on the target: the magnet, on, came ")
    assert _mm(final.text) < 10


def test_a_grab_the_track_knows_is_off_by_more_than_the_radius_is_missed():
    run = grab(noise_m=0.002, offset_m=0.020)
    final = run.updates(2)[-1]
    assert (final.state, final.refusal) == (RequestState.FAILED, Refusal.MISSED), final.text
    assert "mm from the target" in final.text
    assert _mm(final.text) > GRAB_CAPTURE_RADIUS_M * 1e3


def test_a_grab_near_the_object_but_too_uncertain_to_hold_it_is_missed():
    """The object keeps 13 mm from the magnet, within the radius, but the estimate's error
    (the attitude's and the fixes', about 3 mm) leaves it under the confidence at every look:
    the arm cannot say the magnet holds the object."""
    run = grab(noise_m=0.002, offset_m=0.013)
    final = run.updates(2)[-1]
    assert (final.state, final.refusal) == (RequestState.FAILED, Refusal.MISSED), final.text
    assert f"under {GRAB_CONFIDENCE * 100:.0f} %" in final.text
    assert "never seen keeping" not in final.text, "the best look is the fixes'"
    assert _mm(final.text) < GRAB_CAPTURE_RADIUS_M * 1e3, "the estimate alone is within it"


def test_a_grab_whose_target_is_no_longer_seen_when_the_magnet_comes_on_is_missed():
    run = grab(noise_m=0.002, offset_m=0.0, seen_for_s=0.0)
    final = run.updates(2)[-1]
    assert (final.state, final.refusal) == (RequestState.FAILED, Refusal.MISSED), final.text
    assert "not judged" in final.text


def test_a_grab_the_track_alone_puts_on_the_object_is_missed():
    """The camera loses the object 0.95 s after the magnet's command, just before the magnet is
    ON: the track still predicts the still object at the magnet (its intercept ends a second
    after the last fix), but no fix sees the object keep with the magnet. The track's look is
    reported, never taken for a capture."""
    run = grab(noise_m=0.002, offset_m=0.0, seen_for_s=0.95)
    final = run.updates(2)[-1]
    assert (final.state, final.refusal) == (RequestState.FAILED, Refusal.MISSED), final.text
    assert _mm(final.text) < 5, "the track's look had the magnet on the object"


# ---------------------------------------------------------------- the probability itself


@given(
    st.floats(0.0, 0.05),
    st.floats(1e-4, 0.02),
    st.floats(0.001, 0.05),
    st.floats(0.0, 0.01),
)
def test_capture_probability_is_a_probability_falling_with_the_miss_and_rising_with_the_radius(
    miss: float, sigma: float, radius: float, more: float
) -> None:
    p = capture_probability(miss, sigma, radius)
    assert 0.0 <= p <= 1.0
    assert capture_probability(miss + more, sigma, radius) <= p + 1e-9
    assert capture_probability(miss, sigma, radius + more) >= p - 1e-9


@given(st.floats(1e-4, 0.02), st.floats(0.001, 0.05))
def test_capture_probability_at_no_miss_is_the_chi_square_cdf_of_three_dof(sigma, radius):
    r = radius / sigma
    chi3 = math.erf(r / math.sqrt(2.0)) - math.sqrt(2.0 / math.pi) * r * math.exp(-r * r / 2)
    assert capture_probability(0.0, sigma, radius) == pytest.approx(chi3, abs=1e-9)
    assert capture_probability(1e-9, sigma, radius) == pytest.approx(chi3, abs=1e-6)


@pytest.mark.parametrize(("miss", "sigma"), [(0.005, 0.003), (0.010, 0.004), (0.020, 0.006)])
def test_capture_probability_matches_sampling(miss: float, sigma: float) -> None:
    import random

    rng = random.Random(1)
    n = 40_000
    inside = sum(
        math.dist((miss + rng.gauss(0, sigma), rng.gauss(0, sigma), rng.gauss(0, sigma)), (0, 0, 0))
        <= GRAB_CAPTURE_RADIUS_M
        for _ in range(n)
    )
    assert capture_probability(miss, sigma, GRAB_CAPTURE_RADIUS_M) == pytest.approx(
        inside / n, abs=0.01
    )


@settings(max_examples=50, deadline=None)
@given(
    st.floats(0.0, 0.1),
    st.floats(-0.3, 0.3),
    st.floats(-0.3, 0.3),
    st.floats(-0.5, 0.5),
)
def test_a_yaw_error_moves_the_object_by_the_levers_horizontal_part_only(
    yaw_var: float, x: float, y: float, z: float
) -> None:
    """A yaw error turns the object about the vertical: straight below the vehicle it moves
    nothing, and the estimate's spread grows with the horizontal lever alone."""
    below = estimate_error_m(0.0, 0.0, yaw_var, (0.0, 0.0, z), 0.0, 0.0)
    assert below == 0.0
    spread = estimate_error_m(0.0, 0.0, yaw_var, (x, y, z), 0.0, 0.0)
    assert math.isclose(spread, math.sqrt(yaw_var * (x * x + y * y)), rel_tol=1e-9, abs_tol=1e-15)
