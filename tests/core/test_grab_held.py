"""A grab whose object keeps with the magnet is done even where the target's track, which
models a still, drifting or deck-borne object, runs away from it: the camera's own fixes, each
against the magnet where it was at the fix's moment (``core.contact``)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from payload_ctrl.core.contact import HELD_FIXES, HELD_SPAN_S, TRAIL_GAP_S, ContactWindow
from payload_ctrl.core.events import (
    MagnetAction,
    MagnetRequest,
    MagnetState,
    Refusal,
    RequestState,
    TargetFrame,
    TargetUpdate,
)
from payload_ctrl.kinematics import forward
from payload_ctrl.kinematics.frames import body_to_level, mat_vec
from tests.core.helpers import GCS, Run, status
from tests.settings import controller_settings

TARGET = (0.10, 0.05, 0.24)
"""A still object in the level frame (m), well inside the arm's reach."""
SWAY_RAD = 0.15
SWAY_HZ = 1.0
"""After the magnet is ON the arm's base joint swings by this much (rad, Hz): the magnet moves
+-20 mm at up to 0.8 m/s^2, as an arm does that a vehicle following a deck's heave carries."""


def _magnet_level(q: tuple[float, float, float]) -> tuple[float, float, float]:
    """Where the magnet is in the level frame (m) in level flight, for joints ``q``."""
    s = controller_settings()
    ee = forward(s.arm, q).end_effector
    x, y, z = body_to_level(mat_vec(s.mount.rotation, ee), 0.0, 0.0)
    return (x, y, z)


TAKEN_AFTER_ON_S = 0.3
"""How long (s) after the magnet came on the object comes onto it (a deck lifting it there)."""
ASIDE_M = 0.03
"""Where the object is (m, along y from ``TARGET``) from the magnet's command until then."""


def grab_carried(offset_m: float) -> tuple[Run, float]:
    """A grab (request 2) in an intercept of ``TARGET``: the board follows the goals until the
    magnet is commanded and reports it ON a second later. The object slides ``ASIDE_M`` away as
    the magnet is commanded, beside the magnet when it comes on; ``TAKEN_AFTER_ON_S`` later it
    is seen where the magnet is, ``offset_m`` (m) along y from it, as the board's base joint
    swings (``SWAY_RAD``): taken and carried (a few mm), or swinging beside it (more than the
    radius). Returns the run and when the object came to the magnet."""
    run = Run().booted()
    run.level_flight()
    commanded_at: float | None = None
    on_at: float | None = None
    q0: tuple[float, float, float] | None = None
    q = (0.0, 0.0, 0.0)
    for i in range(800):  # 8 s at 100 Hz: attitude each step, vision and board at 20 Hz
        if i % 5 == 0:
            x, y, z = TARGET
            if on_at is not None and q0 is not None:
                swing = SWAY_RAD * math.sin(2.0 * math.pi * SWAY_HZ * (run.now - on_at))
                q = (q0[0] + swing, q0[1], q0[2])
            if on_at is not None and run.now >= on_at + TAKEN_AFTER_ON_S:
                x, y, z = _magnet_level(q)
                seen = (x, y + offset_m, z)
            else:
                seen = (x, y + (ASIDE_M if commanded_at is not None else 0.0), z)
            run.send(TargetUpdate(GCS, TargetFrame.LEVEL, seen, run.now - 90.0))
            if commanded_at is None:
                if run.commands():
                    run.send(status(run.commands()[-1].joints_rad))
            elif on_at is None:
                assert run.board is not None
                if run.now - commanded_at > 1.0:
                    on_at, q0 = run.now, run.board.joints_rad
                    q = q0
                    run.send(status(q0, magnet=MagnetState.ON))
                else:
                    run.send(status(run.board.joints_rad, magnet=MagnetState.MAGNETISING))
            else:
                run.send(status(q, magnet=MagnetState.ON))
        if i == 100:
            run.send(MagnetRequest(2, GCS, MagnetAction.GRAB))
        run.attitude()
        if commanded_at is None and run.magnet_commands():
            commanded_at = run.now
        if run.updates(2) and run.last_state(2) is not RequestState.IN_PROGRESS:
            break
    assert on_at is not None, "the arm was on the target and its magnet came on"
    return run, on_at + TAKEN_AFTER_ON_S


def test_an_object_carried_by_the_swinging_magnet_is_judged_by_the_fixes_and_done():
    run, taken_at = grab_carried(offset_m=0.003)
    final = run.updates(2)[-1]
    assert final.state is RequestState.DONE, final.text
    assert final.text.endswith(", the object keeping with it"), final.text
    done_at = next(t for t, o in run.outputs if o is final)
    assert done_at - taken_at < 0.5, "judged within a few fixes of the object coming on"


def test_an_object_swinging_beside_the_magnet_is_missed():
    """The same swing, the object 25 mm from the magnet all along: kept with it, but beside."""
    run, _ = grab_carried(offset_m=0.025)
    final = run.updates(2)[-1]
    assert (final.state, final.refusal) == (RequestState.FAILED, Refusal.MISSED), final.text


# ---------------------------------------------------------------- the window itself


def _window(path, fixes, offset, status_dt=0.025, fix_dt=0.05, latency=0.03):
    """A ``ContactWindow`` fed the magnet along ``path(t)`` at STATUS rate and ``fixes`` fixes at
    ``path(t) + offset(t)``, each arriving ``latency`` s after its stamp; returns it and the
    time of the last arrival."""
    window = ContactWindow(0.01)
    events = [
        (k * status_dt, "status", k * status_dt) for k in range(int(fixes * fix_dt / status_dt) + 4)
    ]
    events += [(0.01 + k * fix_dt + latency, "fix", 0.01 + k * fix_dt) for k in range(fixes)]
    now = 0.0
    for now, kind, t in sorted(events):
        if kind == "status":
            window.on_magnet(now, path(t))
        else:
            m, o = path(t), offset(t)
            window.on_fix(t, (m[0] + o[0], m[1] + o[1], m[2] + o[2]))
    return window, now


def _moving(t: float) -> tuple[float, float, float]:
    return (0.1 + 0.02 * math.sin(6.0 * t), 0.05 + 0.1 * t, 0.24 - 0.3 * t * t)


@given(st.floats(-0.02, 0.02), st.floats(-0.02, 0.02), st.floats(-0.02, 0.02), st.floats(0.0, 0.04))
def test_fixes_that_keep_one_offset_from_a_moving_magnet_give_that_offset(dx, dy, dz, latency):
    window, now = _window(_moving, HELD_FIXES + 3, lambda t: (dx, dy, dz), latency=latency)
    held = window.held_offset(now)
    assert held is not None
    offset, std = held
    # the magnet's path is interpolated between STATUSes 25 ms apart: its curve is not
    assert offset == pytest.approx((dx, dy, dz), abs=1e-3)
    assert std == pytest.approx(0.01 / math.sqrt(HELD_FIXES + 3)), "the whole run"


def test_an_object_passing_the_magnet_fast_is_not_held():
    """At 0.5 m/s past the magnet, through its very point: the offset moves 25 mm per fix."""
    window, now = _window(_moving, HELD_FIXES + 3, lambda t: (0.0, 0.5 * (t - 0.3), 0.0))
    assert window.held_offset(now) is None


@given(
    st.floats(-0.35, 0.35),
    st.floats(-0.35, 0.35),
    st.floats(-0.03, 0.03),
    st.floats(-0.03, 0.03),
    st.floats(0.0, 0.5),
)
def test_a_slow_pass_taken_for_kept_puts_the_offset_on_its_way(vx, vy, cx, cy, t0):
    """Whatever a pass the window takes for an object kept with the magnet, the object's way
    came at least as near the magnet as the offset it gives (a straight way's mean is on it)."""
    window, now = _window(
        _moving, HELD_FIXES + 3, lambda t: (cx + vx * (t - t0), cy + vy * (t - t0), 0.0)
    )
    held = window.held_offset(now)
    if held is not None:
        speed2 = vx * vx + vy * vy
        s = 0.0 if speed2 == 0.0 else -(cx * vx + cy * vy) / speed2  # the way's nearest moment
        nearest = math.hypot(cx + vx * s, cy + vy * s)
        assert nearest <= math.hypot(*held[0]) + 1e-3


def test_fixes_the_trail_cannot_place_or_too_few_or_too_old_say_nothing():
    still = lambda t: TARGET  # noqa: E731
    zero = lambda t: (0.0, 0.0, 0.0)  # noqa: E731
    window, now = _window(still, HELD_FIXES - 1, zero)
    assert window.held_offset(now) is None, "too few"
    window, now = _window(still, HELD_FIXES + 1, zero)
    assert window.held_offset(now) is not None
    assert window.held_offset(now + HELD_SPAN_S) is None, "too old"
    window.clear()
    assert window.held_offset(now) is None and not window.watching
    # STATUSes further apart than the gap place no fix between them
    window, now = _window(still, HELD_FIXES + 1, zero, status_dt=TRAIL_GAP_S * 1.5)
    assert window.held_offset(now) is None
    assert window.magnet_at(-1.0) is None
