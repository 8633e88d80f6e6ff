"""The core's safety rules, each at the edge where a one-line bug would break it.

- a board fault (servo error, SERVO_TIMEOUT, a silent servo) fails what runs and never sends a
  magnet action, whatever request runs (move, park, magnet request, hold);
- a hold's re-solved goal is sent only when the whole way there stays in the region.
"""

import math

import pytest

from payload_ctrl.board.protocol import StatusFlags
from payload_ctrl.core.events import (
    ArmState,
    BoardStatus,
    MagnetAction,
    MagnetRequest,
    MagnetState,
    MoveRequest,
    ParkRequest,
    Refusal,
    RequestState,
    TargetFrame,
    TargetRefused,
)
from payload_ctrl.kinematics import default_arm, default_region
from payload_ctrl.kinematics.path import path_violation
from tests.core.helpers import GCS, Run, status

ARM = default_arm()
REGION = default_region()
TARGET = (0.08, 0.02, 0.24)


def _faulty(q, fault: str, magnet=MagnetState.OFF) -> BoardStatus:
    """A status at ``q`` with one kind of board fault."""
    if fault == "servo error":
        return BoardStatus(q, (False,) * 3, magnet, (0, 0x20, 0), 0, 1, 0)
    if fault == "overload":
        return BoardStatus(q, (False,) * 3, magnet, (0x20, 0, 0), 0, 1, 0)
    if fault == "servo timeout":
        return BoardStatus(q, (False,) * 3, magnet, (0, 0, 0), 0, 1, int(StatusFlags.SERVO_TIMEOUT))
    assert fault == "silent servo"
    q3 = (q[0], q[1], math.nan)
    return BoardStatus(q3, (False,) * 3, magnet, (0, 0, 0), 0, 1, int(StatusFlags.SERVO_TIMEOUT))


def _start_move(run: Run, magnet=MagnetAction.KEEP, hold=False, rid=1) -> None:
    frame = TargetFrame.LEVEL if hold else TargetFrame.BODY_FRD
    run.send(MoveRequest(rid, GCS, frame, TARGET, magnet, hold))
    run.tick()


def _during_move(run: Run) -> None:
    _start_move(run)


def _during_grab_move(run: Run) -> None:
    _start_move(run, magnet=MagnetAction.GRAB)


def _during_park(run: Run) -> None:
    _start_move(run, rid=7)
    run.send(status(run.commands()[-1].joints_rad), 2.0)
    run.send(ParkRequest(1, GCS))
    run.tick()


def _during_magnet_request(run: Run) -> None:
    run.send(MagnetRequest(1, GCS, MagnetAction.GRAB))
    run.tick()
    run.send(status(magnet=MagnetState.MAGNETISING), 0.1)


def _during_release_request(run: Run) -> None:
    run.send(status(magnet=MagnetState.ON), 0.05)
    run.send(MagnetRequest(1, GCS, MagnetAction.RELEASE))
    run.tick()
    run.send(status(magnet=MagnetState.DEMAGNETISING), 0.1)


def _during_hold(run: Run) -> None:
    _start_move(run, hold=True, rid=1)
    run.send(status(run.commands()[-1].joints_rad), 2.0)
    assert run.ctl.arm_state is ArmState.HOLDING


REQUESTS = {
    "move": (_during_move, []),
    "move with grab": (_during_grab_move, []),
    "park": (_during_park, []),
    "magnet grab": (_during_magnet_request, [MagnetAction.GRAB]),
    "magnet release": (_during_release_request, [MagnetAction.RELEASE]),
    "hold": (_during_hold, []),
}


@pytest.mark.parametrize("fault", ["servo error", "overload", "servo timeout", "silent servo"])
@pytest.mark.parametrize("request_kind", list(REQUESTS))
def test_a_board_fault_during_any_request_sends_no_magnet_action(request_kind, fault):
    begin, asked = REQUESTS[request_kind]
    run = Run().booted()
    run.level_flight()
    begin(run)
    q = run.ctl.status(run.now).measured_q
    magnet = run.ctl.magnet_state
    for _ in range(10):  # the fault persists for half a second, the board reporting at 20 Hz
        run.send(_faulty(q, fault, magnet), 0.05)
        run.attitude(roll=0.05)
    assert run.ctl.arm_state is ArmState.FAULT
    assert [m.action for m in run.magnet_commands()] == asked
    assert all(c.magnet is MagnetAction.KEEP for c in run.commands())
    assert run.updates(1)[-1].state in (RequestState.FAILED, RequestState.DONE)
    if request_kind != "hold":
        assert run.updates(1)[-1].state is RequestState.FAILED
        assert run.updates(1)[-1].refusal is Refusal.BOARD_FAULT
    # and once the fault clears, nothing is sent that no request asked for
    sent = len(run.commands())
    for _ in range(10):
        run.send(status(q, magnet=magnet), 0.05)
    assert [m.action for m in run.magnet_commands()] == asked
    assert len(run.commands()) == sent or request_kind == "hold"


# ---------------------------------------------------------------- a hold's way to its goal

HOLD_POINT = (-0.06, -0.14, 0.18)
"""A LEVEL point near the box's -y face: 10 degrees of roll put the direct way to the new goal
outside the box (about 12 % along)."""


def _holding_near_a_face() -> Run:
    run = Run().booted()
    run.level_flight()
    run.send(MoveRequest(1, GCS, TargetFrame.LEVEL, HOLD_POINT, MagnetAction.KEEP, True))
    run.tick()
    assert run.last_state(1) is RequestState.IN_PROGRESS, run.updates(1)
    for cmd in run.commands():  # the board follows each goal
        run.send(status(cmd.joints_rad), 0.5)
    run.tick()
    assert run.last_state(1) is RequestState.DONE
    assert run.ctl.arm_state is ArmState.HOLDING
    return run


def test_a_hold_never_sends_a_goal_whose_way_leaves_the_region():
    run = _holding_near_a_face()
    start = run.ctl.status(run.now).measured_q
    before = len(run.commands())
    for _ in range(100):  # one second at 10 degrees of roll, the arm staying where it is
        run.attitude(roll=math.radians(10))
    goals = run.commands()[before:]
    for g in goals:
        assert path_violation(ARM, REGION, start, g.joints_rad, include_start=False) is None
    refusals = [o for _, o in run.outputs if isinstance(o, TargetRefused)]
    assert refusals, "the re-solved goal is unreachable without leaving the box: say so"
    assert all(r.refusal is Refusal.WORK_REGION for r in refusals)
    assert "on the way" in refusals[0].text
