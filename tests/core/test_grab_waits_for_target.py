"""``control.grab_waits_for_target``: a GRAB that comes before any streamed target (a capture
mission's DO_GRIPPER while the camera has not yet seen the object) waits for one and for a goal
on it, instead of switching the magnet at once with nothing under it."""

import math
import re

from payload_ctrl.core.controller import Controller
from payload_ctrl.core.events import (
    MagnetAction,
    MagnetCommandOut,
    MagnetRequest,
    MagnetState,
    RequestState,
    TargetFrame,
    TargetUpdate,
)
from payload_ctrl.core.grab import GRAB_CAPTURE_RADIUS_M
from payload_ctrl.core.targets import level_target_to_arm
from payload_ctrl.core.tracking import GRAB_ON_AHEAD_S, GRAB_ON_TARGET_WAIT_S
from payload_ctrl.kinematics import forward
from tests.core.helpers import GCS, Run, status
from tests.settings import controller_settings

TARGET = (0.123, 0.035, 0.206)
"""A level point 35 mm to the side of the parked magnet."""


def _run(waits: bool) -> tuple[Run, Controller]:
    core = Controller(controller_settings(grab_waits_for_target=waits))
    run = Run(core).booted()
    run.level_flight()
    return run, core


def _fly(run: Run, seconds: float, target_from_s: float = math.inf) -> list[float]:
    """Step at 100 Hz; from ``target_from_s`` the target streams at 20 Hz and the servos are at
    each goal; the magnet's distance from the target whenever a magnet command goes out."""
    settings = controller_settings()
    target_arm = level_target_to_arm(TARGET, 0.0, 0.0, settings.mount)
    start, at_magnet = run.now, []
    for i in range(round(seconds * 100)):
        if i % 5 == 0 and run.now - start >= target_from_s:
            run.send(TargetUpdate(GCS, TargetFrame.LEVEL, TARGET, run.now - 90.0))
            if run.commands():
                state = MagnetState.ON if run.magnet_commands() else MagnetState.OFF
                run.send(status(run.commands()[-1].joints_rad, magnet=state))
        before = len(run.outputs)
        run.attitude()
        if any(isinstance(o, MagnetCommandOut) for _, o in run.outputs[before:]):
            assert run.board is not None
            magnet = forward(settings.arm, run.board.joints_rad).end_effector
            at_magnet.append(math.dist(magnet, target_arm))
    return at_magnet


def test_a_grab_before_the_target_waits_for_it_and_magnetises_on_it():
    run, _ = _run(waits=True)
    run.send(MagnetRequest(2, GCS, MagnetAction.GRAB))
    assert run.last_state(2) is RequestState.IN_PROGRESS
    assert _fly(run, 1.0) == [], "no magnet command without a target"
    at_magnet = _fly(run, 3.0, target_from_s=0.0)  # the camera sees it 1 s after the grab
    assert len(at_magnet) == 1, at_magnet  # once the intercept has a goal on the target
    # judged on the track as any grab in an intercept is (here a track of two seconds), the
    # magnet held on the target meanwhile
    answer = run.updates(2)[-1]
    assert answer.state is RequestState.DONE, answer
    came = re.search(r"the magnet, on, came (\d+) mm from it", answer.text)
    assert came is not None and int(came[1]) <= GRAB_CAPTURE_RADIUS_M * 1e3, answer


def test_a_grab_that_never_sees_a_target_fails_and_leaves_the_magnet_off():
    run, _ = _run(waits=True)
    run.send(MagnetRequest(2, GCS, MagnetAction.GRAB))
    _fly(run, GRAB_ON_TARGET_WAIT_S + 0.5)
    assert run.magnet_commands() == []
    assert run.last_state(2) is RequestState.FAILED


def test_by_default_a_grab_with_no_target_switches_the_magnet_at_once():
    run, _ = _run(waits=False)
    run.send(MagnetRequest(2, GCS, MagnetAction.GRAB))
    assert len(run.magnet_commands()) == 1


def test_a_grab_after_an_intercept_ended_waits_for_a_new_one():
    """The last re-solve of an intercept that has ended (its target silent) found a goal on the
    target: that is no target now, and a grab must not magnetise on it."""
    run, _ = _run(waits=True)
    _fly(run, 1.5, target_from_s=0.0)  # an intercept, its goals on the target
    _fly(run, 2.0)  # the camera falls silent: the intercept ends
    run.send(MagnetRequest(2, GCS, MagnetAction.GRAB))
    _fly(run, 1.0)
    assert run.magnet_commands() == [], "magnetised on an intercept that had ended"
    _fly(run, 2.0, target_from_s=0.0)
    assert len(run.magnet_commands()) == 1, "a new intercept: it magnetises"
    assert run.last_state(2) is RequestState.DONE


def test_a_goal_on_the_target_too_late_for_the_magnet_to_come_on_in_time_switches_nothing():
    """The grab's whole time is 4.5 s (PX4 waits 5 s for its answer): a goal on the target that
    comes when the magnet could no longer come on in that time leaves the magnet off."""
    run, _ = _run(waits=True)
    run.send(MagnetRequest(2, GCS, MagnetAction.GRAB))
    late = GRAB_ON_TARGET_WAIT_S - GRAB_ON_AHEAD_S + 0.3
    _fly(run, GRAB_ON_TARGET_WAIT_S + 0.5, target_from_s=late)
    assert run.magnet_commands() == []
    assert run.last_state(2) is RequestState.FAILED
