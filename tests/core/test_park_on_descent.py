"""The arm parks by itself when the vehicle descends while the arm is idle with the magnet off:
a mission ends parked whichever client flew it (docs/missions.md, "How a mission ends")."""

from __future__ import annotations

import pytest

from payload_ctrl.core.controller import CORE_REQUEST_ID
from payload_ctrl.core.events import (
    ArmState,
    MagnetState,
    MoveRequest,
    RequestState,
    TargetFrame,
    VehiclePosition,
)
from payload_ctrl.core.vehicle import LANDING_DESCENT_M_S
from payload_ctrl.kinematics import Box, WorkRegion, default_arm, default_region, forward
from tests.core.helpers import GCS, PARK, Run, status
from tests.settings import controller_settings

SOMEWHERE = (0.08, 0.02, 0.24)
"""A body-frame point the default arm reaches (m), away from the parking pose."""


def moved_away(magnet: MagnetState = MagnetState.OFF) -> Run:
    """A booted arm moved to ``SOMEWHERE`` and settled there (IDLE), the magnet ``magnet``."""
    run = Run().booted()
    run.send(MoveRequest(1, GCS, TargetFrame.BODY_FRD, SOMEWHERE))
    run.tick()
    goal = run.commands()[-1].joints_rad
    run.send(status(goal, magnet=magnet), 1.0)
    assert run.last_state(1) is RequestState.DONE
    assert run.ctl.arm_state is ArmState.IDLE
    return run


def sinking(run: Run, down_m_s: float, samples: int = 5) -> None:
    """LOCAL_POSITION_NED at 10 Hz with the vehicle sinking at ``down_m_s``."""
    for _ in range(samples):
        run.send(VehiclePosition(run.now, (0.0, 0.0, -1.0), (0.0, 0.0, down_m_s)), 0.1)


def parks(run: Run) -> int:
    """How many commands went out to the parking pose."""
    return sum(1 for c in run.commands() if c.joints_rad == PARK)


def test_an_idle_arm_parks_once_when_the_vehicle_descends():
    run = moved_away()
    sinking(run, 0.5)
    assert parks(run) == 1, "one park for the descent, not one per position"
    assert run.updates(CORE_REQUEST_ID)[0].state is RequestState.IN_PROGRESS
    assert "parking: the vehicle descends" in run.texts()
    run.send(status(PARK), 1.0)
    assert run.ctl.arm_state is ArmState.PARKED
    assert run.last_state(CORE_REQUEST_ID) is RequestState.DONE


@pytest.mark.parametrize(
    ("down_m_s", "magnet"),
    [
        (LANDING_DESCENT_M_S * 0.9, MagnetState.OFF),  # a hover's vertical wander
        (-0.5, MagnetState.OFF),  # climbing
        (0.5, MagnetState.ON),  # carrying an object: it stays where it hangs
    ],
    ids=["hovering", "climbing", "magnet on"],
)
def test_no_park_without_a_descent_or_with_the_magnet_on(down_m_s, magnet):
    run = moved_away(magnet)
    sinking(run, down_m_s)
    assert parks(run) == 0
    assert run.ctl.arm_state is ArmState.IDLE


def test_a_descent_does_not_interrupt_a_running_request_and_parks_after_a_new_descent():
    run = Run().booted()
    run.send(MoveRequest(1, GCS, TargetFrame.BODY_FRD, SOMEWHERE))
    run.tick()
    goal = run.commands()[-1].joints_rad
    sinking(run, 0.5)  # the move still runs (the board has not reported it there)
    assert parks(run) == 0 and run.last_state(1) is RequestState.IN_PROGRESS
    run.send(status(goal), 1.0)
    sinking(run, 0.5)  # the same descent: the arm is idle now
    assert parks(run) == 1


def test_a_hold_goes_on_through_a_descent():
    """The grab's descent over the object: the arm holds its point, nothing parks it."""
    run = Run().booted()
    run.level_flight()
    run.send(MoveRequest(1, GCS, TargetFrame.LEVEL, SOMEWHERE, hold=True))
    run.tick()
    run.send(status(run.commands()[-1].joints_rad), 0.5)
    assert run.ctl.arm_state is ArmState.HOLDING
    sinking(run, 0.5)
    assert parks(run) == 0
    assert run.ctl.arm_state is ArmState.HOLDING


def test_a_park_the_region_refuses_is_said():
    """Nobody outside waits for the core's own park: a refusal (here a keep-out across every way
    back) is said in a text, and the arm stays where it is."""
    run = moved_away()
    q = run.commands()[-1].joints_rad
    middle = ((q[0] + PARK[0]) / 2, (q[1] + PARK[1]) / 2, (q[2] + PARK[2]) / 2)
    x, y, z = forward(default_arm(), middle).end_effector
    # wide enough to cross the joint-at-a-time ways home too
    bar = Box((x - 0.03, y - 0.03, z - 0.03), (x + 0.03, y + 0.03, z + 0.03), "bar")
    run.ctl.reconfigure(controller_settings(region=WorkRegion(default_region().allowed, (bar,))))
    sinking(run, 0.5)
    assert parks(run) == 0
    assert any(t.startswith("parking refused: park: ") for t in run.texts()), run.texts()
