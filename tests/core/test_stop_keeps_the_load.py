"""A STOP stops the arm where it is and never drops the load: only an explicit release does."""

import pytest

from payload_ctrl.core.events import (
    MagnetAction,
    MagnetState,
    MoveRequest,
    RequestState,
    StopRequest,
    TargetFrame,
)
from tests.core.helpers import GCS, Run, status

TARGET = (0.08, 0.02, 0.24)


@pytest.mark.parametrize("hold", [False, True], ids=["moving", "holding"])
def test_a_stop_while_carrying_the_load_keeps_the_magnet(hold: bool):
    run = Run().booted(status(magnet=MagnetState.ON))  # the load is on the magnet
    run.level_flight()
    frame = TargetFrame.LEVEL if hold else TargetFrame.BODY_FRD
    run.send(MoveRequest(1, GCS, frame, TARGET, MagnetAction.KEEP, hold))
    run.tick()
    assert run.last_state(1) is RequestState.IN_PROGRESS
    halfway = run.commands()[-1].joints_rad
    run.send(status(halfway, moving=(True, True, True), magnet=MagnetState.ON), 0.05)
    before = len(run.commands())
    run.send(StopRequest(2, GCS))
    run.tick()
    assert run.last_state(2) is RequestState.DONE
    stop_goals = run.commands()[before:]
    assert stop_goals, "a stop sends the arm's own pose as its goal"
    assert [c.magnet for c in stop_goals] == [MagnetAction.KEEP] * len(stop_goals)
    assert run.magnet_commands() == [], "the stop released the load"
