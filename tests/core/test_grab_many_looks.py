"""A grab is judged at every STATUS, so its test must hold over all its looks, not one: the run
of fixes that kept one offset from the magnet grows and tightens about the truth (``core.contact``),
where a window sliding over five fixes gave a fresh chance every quarter second."""

from __future__ import annotations

import math
import random
from collections.abc import Callable

import pytest

from payload_ctrl.core.contact import HELD_FIXES, ContactWindow
from payload_ctrl.core.grab import GRAB_CAPTURE_RADIUS_M, GRAB_CONFIDENCE, capture_probability
from payload_ctrl.core.tracking import GRAB_ON_AHEAD_S, GRAB_ON_TARGET_WAIT_S

STATUS_S = 0.025
FIX_S = 0.05
GRAB_S = GRAB_ON_TARGET_WAIT_S - GRAB_ON_AHEAD_S
"""A grab's longest wait for the object to keep with the magnet, near enough (s): its time less
the magnet's cycle."""


def _done_at(
    offset_m: Callable[[float], float], noise_m: float, configured_m: float, grabs: int = 200
) -> list[float]:
    """When (s) each of ``grabs`` is answered done (inf: never) of an object kept
    ``offset_m(t)`` (m) from a still magnet, seen by a camera of ``noise_m`` (m, per axis)
    against ``configured_m``, judged at every STATUS as ``RequestRunner`` does, with the fix
    noise alone (a still vehicle)."""
    rng = random.Random(20261224)
    times = []
    for _ in range(grabs):
        window = ContactWindow(configured_m)
        fix_at = 0.01
        done_at = math.inf
        for k in range(int(GRAB_S / STATUS_S)):
            now = k * STATUS_S
            window.on_magnet(now, (0.0, 0.0, 0.0))
            if now >= fix_at:
                noise = [rng.gauss(0.0, noise_m) for _ in range(3)]
                window.on_fix(fix_at, (offset_m(fix_at) + noise[0], noise[1], noise[2]))
                fix_at += FIX_S
            held = window.held_offset(now)
            if held is not None:
                p = capture_probability(math.hypot(*held[0]), held[1], GRAB_CAPTURE_RADIUS_M)
                if p >= GRAB_CONFIDENCE:
                    done_at = now
                    break
        times.append(done_at)
    return times


def _done_share(offset_m: float, noise_m: float, configured_m: float) -> float:
    """The share of grabs answered done of an object kept ``offset_m`` from the magnet."""
    times = _done_at(lambda t: offset_m, noise_m, configured_m)
    return sum(math.isfinite(t) for t in times) / len(times)


def test_an_object_steady_beside_the_magnet_is_almost_never_answered_done():
    """20 mm off, past the 15 mm of a capture: a window of five fixes sliding over the grab's
    3.5 s answered 7 % of these done; the growing run 0.5 %."""
    assert _done_share(0.020, 0.010, 0.010) <= 0.02
    assert _done_share(0.020, 0.015, 0.015) <= 0.02, "a noisier camera, configured as such"
    assert _done_share(0.025, 0.004, 0.010) == 0.0, "a good camera"


def test_an_object_on_the_magnet_is_answered_done_by_a_camera_as_noisy_as_configured():
    """Taken (offset 0): a 15 mm camera configured as such is done in 100 % of grabs (the sliding
    window's scatter over five fixes: 0 %), a 4 mm one at once."""
    assert _done_share(0.0, 0.015, 0.015) >= 0.98
    assert _done_share(0.0, 0.004, 0.010) == 1.0
    assert _done_share(0.010, 0.004, 0.010) >= 0.98, "10 mm off: still a capture"


def test_fixes_that_break_the_run_cut_it_to_the_object_s_new_offset():
    """An object that slides 60 mm to a new offset: the first fixes there move the run's mean
    toward it (one fix is not yet a break), and once they break the run it keeps none of the
    old ones: from ``HELD_FIXES`` fixes after the slide on, the estimate is the new offset."""
    window = ContactWindow(0.01)
    for k in range(60):
        now = k * FIX_S
        window.on_magnet(now, (0.0, 0.0, 0.0))
        window.on_fix(now, (0.06 if k < 20 else 0.0, 0.0, 0.0))
        held = window.held_offset(now)
        if k < HELD_FIXES - 1:
            assert held is None, k
        elif k < 20:
            assert held is not None and held[0][0] == pytest.approx(0.06), k
        elif k < 20 + HELD_FIXES - 1:
            assert held is None or 0.0 < held[0][0] < 0.06, k
        else:
            assert held is not None and held[0][0] == pytest.approx(0.0, abs=1e-12), k


def test_an_object_the_magnet_takes_is_answered_done_soon_after():
    """Kept 20 mm off for two seconds (the arm following it), then taken (offset 0): the fixes
    since the take break from the older ones within a quarter second and judge alone (95 % of
    grabs done by 0.23 s); the run's spread alone, against the configured 10 mm, took 0.78 s."""
    taken_s = 2.0
    times = _done_at(lambda t: 0.020 if t < taken_s else 0.0, 0.004, 0.010)
    after = sorted(t - taken_s for t in times)
    assert after[0] > 0.0, "never done before the take"
    assert after[int(0.95 * len(after))] <= 0.3


def test_fixes_older_than_the_run_s_span_leave_it():
    """A second of fixes, the camera blind for two, then five more at the same offset: the run
    is the five (its error one fix's over five), not a mean over fixes seconds old."""
    window = ContactWindow(0.01)
    times = [k * FIX_S for k in range(20)] + [3.0 + k * FIX_S for k in range(HELD_FIXES)]
    for t in times:
        window.on_magnet(t, (0.0, 0.0, 0.0))
        window.on_fix(t, (0.02, 0.0, 0.0))
    held = window.held_offset(times[-1])
    assert held is not None
    assert held[1] == pytest.approx(0.01 / math.sqrt(HELD_FIXES))


def test_a_new_fix_noise_starts_the_run_again_and_the_same_keeps_it():
    """A run kept against 10 mm is no run against 2 mm: set lower, it starts again."""
    window = ContactWindow(0.01)
    for k in range(10):
        window.on_magnet(k * FIX_S, (0.0, 0.0, 0.0))
        window.on_fix(k * FIX_S, (0.0, 0.005 * (-1) ** k, 0.0))
    now = 9 * FIX_S
    assert window.held_offset(now) is not None
    window.set_fix_noise(0.01)
    assert window.held_offset(now) is not None, "the same noise: the run is kept"
    window.set_fix_noise(0.002)
    assert window.held_offset(now) is None
