"""A grab waiting in an intercept magnetises only for a goal on the target, never for one that is
only part of the way there (the safe part of a straight way that crosses a keep-out box)."""

from payload_ctrl.core.controller import Controller
from payload_ctrl.core.events import (
    MagnetAction,
    MagnetRequest,
    RequestState,
    TargetFrame,
    TargetRefused,
    TargetUpdate,
)
from payload_ctrl.kinematics import default_region
from payload_ctrl.kinematics.region import Box, WorkRegion
from tests.core.helpers import GCS, Run, status
from tests.settings import controller_settings

TARGET = (0.123, 0.035, 0.206)
"""A level point 35 mm to the side of the parked magnet (0.123, 0, 0.206): a turn of joint 1
of about 16 degrees, well within the arm's reach."""
WALL = Box((0.10, 0.015, 0.15), (0.16, 0.025, 0.26), "wall")
"""A keep-out box across that turn: the straight way to the target stops at its face, 20 mm or
more from the target, and the arm waits there."""
SHORT_OF_EACH_GOAL = 0.5
"""The board reports each goal reached only this fraction of the way from where it was (slow
servos): the arm creeps to the wall's face, ever nearer each partial goal."""


def test_a_waiting_grab_does_not_magnetise_at_a_goal_part_of_the_way_to_the_target():
    region = WorkRegion(default_region().allowed, (WALL,))
    settings = controller_settings(region=region)
    run = Run(Controller(settings)).booted()
    run.level_flight()
    for i in range(500):  # 5 s at 100 Hz: the target at 20 Hz, the board's status with it
        if i % 5 == 0:
            run.send(TargetUpdate(GCS, TargetFrame.LEVEL, TARGET, run.now - 90.0))
            if run.commands() and run.board is not None:
                goal, here = run.commands()[-1].joints_rad, run.board.joints_rad
                run.send(
                    status(
                        tuple(
                            a + SHORT_OF_EACH_GOAL * (b - a)
                            for a, b in zip(here, goal, strict=True)
                        )
                    )
                )
        if i == 6:  # once the intercept runs
            run.send(MagnetRequest(2, GCS, MagnetAction.GRAB))
        run.attitude()
    parts = [o.text for _, o in run.outputs if isinstance(o, TargetRefused)]
    assert any(t.endswith("going part of the way") for t in parts), parts
    assert run.magnet_commands() == []
    assert run.last_state(2) is RequestState.FAILED
