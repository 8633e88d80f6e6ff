"""``Controller.grab_outlook``: what a grab in an intercept would find now, asked at every step
of one, changes nothing the controller does (bench/bench_grab_timing.py asks it each 10 ms of
a mission and takes the mission as it would have flown)."""

from __future__ import annotations

import math
import random

from payload_ctrl.core.events import TargetFrame, TargetUpdate, VehiclePosition
from tests.core.helpers import GCS, Run, status

OBJECT_NED = (0.10, 0.05, -1.76)
"""A still object 0.24 m under a vehicle hovering 2 m up (NED, m)."""


def _intercept(ask: bool) -> tuple[Run, list[tuple[bool, float | None]]]:
    """Five seconds of an intercept under a hover swaying +-2 cm; the outlook asked at each
    step when ``ask``."""
    run = Run().booted()
    run.level_flight()
    rng = random.Random(5)
    outlooks: list[tuple[bool, float | None]] = []
    start = run.now
    for i in range(500):
        sway = 0.02 * math.sin(2.0 * math.pi * (run.now - start) / 3.0)
        if i % 3 == 0:
            run.send(VehiclePosition(run.now - 90.0, (sway, 0.0, -2.0), (0.0, 0.0, 0.0)))
        if i % 5 == 0:
            fix = tuple(x + rng.gauss(0.0, 0.001) for x in OBJECT_NED)
            run.send(TargetUpdate(GCS, TargetFrame.LOCAL_NED, fix, run.now - 90.0))  # type: ignore[arg-type]
            if len(run.commands()) >= 2:  # the servos a goal behind
                run.send(status(run.commands()[-2].joints_rad))
        run.attitude()
        if ask:
            on_target, estimate = run.ctl.grab_outlook(run.now)
            outlooks.append((on_target, None if estimate is None else estimate.miss_m))
    return run, outlooks


def test_asking_the_outlook_at_every_step_changes_nothing_the_controller_does():
    quiet, _ = _intercept(ask=False)
    asked, outlooks = _intercept(ask=True)
    assert asked.outputs == quiet.outputs
    assert len(quiet.commands()) >= 40, "the intercept sent goals"
    misses = [m for _, m in outlooks if m is not None]
    assert len(misses) >= 400, "an estimate while the intercept ran"
    assert any(on for on, _ in outlooks), "the arm came on the object"
    assert min(misses) < 0.005


def test_without_an_intercept_the_outlook_is_no_grab_and_no_estimate():
    run = Run().booted()
    run.level_flight()
    assert run.ctl.grab_outlook(run.now) == (False, None)
