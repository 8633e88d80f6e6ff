"""The control lock (docs/mavlink.md "Control"): while a sender holds control, no one else moves
the arm or the magnet (move, hold, park, gripper, streamed targets); STOP stays open to all."""

import pytest

from payload_ctrl.core.events import Refusal, Requester, StopRequest
from payload_ctrl.mavlink.ids import MavResult
from payload_ctrl.mavlink.messages import CommandAckOut
from tests.mavlink.test_component import (
    CONTROL,
    GCS,
    HOLD,
    MOVE,
    PARK,
    STOP,
    acks,
    cmd,
    make,
    of,
    requests,
)

MAV_CMD_DO_GRIPPER = 211
SAME_SYSTEM = Requester(GCS.sysid, GCS.compid + 1)
SAME_COMPONENT = Requester(GCS.sysid - 1, GCS.compid)

COMMANDS = {
    "move": cmd(MOVE, 12, 0, 0, 0, 0.1, 0, 0.1).params,
    "hold": cmd(HOLD, 20, 0, 0, 0, 0.1, 0, 0.2).params,
    "park": cmd(PARK).params,
    "gripper": cmd(MAV_CMD_DO_GRIPPER, 50, 1).params,
}
NUMBERS = {"move": MOVE, "hold": HOLD, "park": PARK, "gripper": MAV_CMD_DO_GRIPPER}


@pytest.mark.parametrize("other", [SAME_SYSTEM, SAME_COMPONENT], ids=["same sysid", "same compid"])
@pytest.mark.parametrize("name", list(COMMANDS))
def test_only_the_controller_moves_the_arm(name, other):
    comp = make()
    assert acks(comp.step(1.0, cmd(CONTROL, 1))) == [(MavResult.ACCEPTED, 0)]
    outs = comp.step(1.1, cmd(NUMBERS[name], *COMMANDS[name], source=other))
    refused = [(a.result, a.result_param2) for a in of(outs, CommandAckOut)]
    assert refused == [(MavResult.DENIED, Refusal.NOT_IN_CONTROL)]
    assert requests(outs) == []
    # the controller itself is served
    mine = comp.step(1.2, cmd(NUMBERS[name], *COMMANDS[name]))
    assert requests(mine)


@pytest.mark.parametrize("other", [SAME_SYSTEM, SAME_COMPONENT], ids=["same sysid", "same compid"])
def test_stop_is_open_to_anyone_while_someone_holds_control(other):
    comp = make()
    comp.step(1.0, cmd(CONTROL, 1))
    assert of(comp.step(1.1, cmd(STOP, source=other)), StopRequest)
