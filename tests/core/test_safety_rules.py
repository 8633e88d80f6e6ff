"""The core's safety rules, each at the edge where a one-line bug would break it.

- a board fault (servo error, SERVO_TIMEOUT, a silent servo, a servo's alarm Shutdown) fails
  what runs and never sends a magnet action, whatever request runs (move, park, magnet request,
  hold);
- a hold's re-solved goal is sent only when the whole way there stays in the region.
"""

import math

import pytest

from payload_ctrl.core.events import (
    ArmState,
    BoardFlags,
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
from tests.core.helpers import GCS, PARK, Run, status

ARM = default_arm()
REGION = default_region()
TARGET = (0.08, 0.02, 0.24)


def _faulty(q, fault: str, magnet=MagnetState.OFF) -> BoardStatus:
    """A status at ``q`` with one kind of board fault."""
    if fault == "servo error":
        return BoardStatus(q, (False,) * 3, magnet, (0, 0x20, 0), 0, 1, BoardFlags.NONE)
    if fault == "overload":
        return BoardStatus(q, (False,) * 3, magnet, (0x20, 0, 0), 0, 1, BoardFlags.NONE)
    if fault == "servo timeout":
        return BoardStatus(q, (False,) * 3, magnet, (0, 0, 0), 0, 1, BoardFlags.SERVO_TIMEOUT)
    if fault == "servo shutdown":  # its error bits gone, its Torque Limit still 0
        shutdown = BoardFlags.SERVO_SHUTDOWN
        return BoardStatus(q, (False,) * 3, magnet, (0, 0, 0), 0, 1, shutdown)
    assert fault == "silent servo"
    q3 = (q[0], q[1], math.nan)
    return BoardStatus(q3, (False,) * 3, magnet, (0, 0, 0), 0, 1, BoardFlags.SERVO_TIMEOUT)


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


@pytest.mark.parametrize(
    "fault", ["servo error", "overload", "servo timeout", "servo shutdown", "silent servo"]
)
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
"""A LEVEL point near the box's -y face: with 10 degrees of roll the re-solved goal is inside the
box, but the straight way to it from where the arm holds leaves it (10-12 % along)."""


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


def test_a_hold_whose_way_leaves_the_region_goes_on_safely_and_says_so():
    run = _holding_near_a_face()
    start = run.ctl.status(run.now).measured_q
    before = len(run.commands())
    for _ in range(100):  # the arm staying where it is while the vehicle rolls 10 degrees
        run.attitude(roll=math.radians(10))
    goals = run.commands()[before:]
    assert goals, "the arm waits where it is instead of going the safe part of the way"
    for g in goals:  # the way at the speeds sent
        why = path_violation(
            ARM, REGION, start, g.joints_rad, include_start=False, speeds=g.speeds_rad_s
        )
        assert why is None
    texts = [o.text for _, o in run.outputs if isinstance(o, TargetRefused)]
    assert any(t.endswith(("; stepping round it", "; going part of the way")) for t in texts)


def test_a_hold_never_sends_a_goal_whose_way_leaves_the_region():
    run = _holding_near_a_face()
    start = run.ctl.status(run.now).measured_q
    before = len(run.commands())
    for _ in range(100):  # one second at 10 degrees of roll, the arm staying where it is
        run.attitude(roll=math.radians(10))
    goals = run.commands()[before:]
    for g in goals:  # the way at the speeds sent
        why = path_violation(
            ARM, REGION, start, g.joints_rad, include_start=False, speeds=g.speeds_rad_s
        )
        assert why is None
    refusals = [o for _, o in run.outputs if isinstance(o, TargetRefused)]
    assert refusals, "the re-solved goal is unreachable without leaving the box: say so"
    assert all(r.refusal is Refusal.WORK_REGION for r in refusals)
    assert "on the way" in refusals[0].text


# ---------------------------------------------------------------- faults, gates and ways, one each


@pytest.mark.parametrize("joint", range(3))
def test_a_servo_error_on_any_joint_is_a_fault(joint):
    errors = [0, 0, 0]
    errors[joint] = 0x20
    run = Run().booted()
    run.send(status(errors=(errors[0], errors[1], errors[2])), 0.05)
    assert run.ctl.arm_state is ArmState.FAULT


@pytest.mark.parametrize("joint", range(3))
def test_a_silent_servo_is_a_fault_even_without_the_timeout_flag(joint):
    q = list(PARK)
    q[joint] = math.nan
    run = Run().booted()
    run.send(
        BoardStatus(
            (q[0], q[1], q[2]), (False,) * 3, MagnetState.OFF, (0, 0, 0), 0, 1, BoardFlags.NONE
        )
    )
    assert run.ctl.arm_state is ArmState.FAULT
    run.send(MoveRequest(2, GCS, TargetFrame.BODY_FRD, TARGET, MagnetAction.KEEP, False))
    assert run.updates(2)[-1].refusal is Refusal.BOARD_FAULT


def test_a_move_waits_for_a_magnet_change_nobody_is_running():
    """The magnet changes (a grab from before a restart, say): no move starts until it ends."""
    run = Run().booted()
    run.send(status(magnet=MagnetState.MAGNETISING), 0.05)
    run.send(MoveRequest(1, GCS, TargetFrame.BODY_FRD, TARGET, MagnetAction.KEEP, False))
    assert run.last_state(1) is RequestState.BUSY
    assert run.commands() == []


def test_a_ned_target_needs_a_fresh_position():
    from payload_ctrl.core.events import VehiclePosition

    run = Run().booted()
    stale = run.ctl.settings.position_stale_s
    run.send(VehiclePosition(run.now - 90.0, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0)))
    run.level_flight(stale + 0.2)  # the attitude stays fresh, the position does not
    run.send(
        MoveRequest(1, GCS, TargetFrame.LOCAL_NED, (0.08, 0.0, -1.76), MagnetAction.KEEP, False)
    )
    assert run.updates(1)[-1].refusal is Refusal.NO_POSITION
    assert run.commands() == []


def _holding(run: Run) -> None:
    run.level_flight()
    run.send(MoveRequest(1, GCS, TargetFrame.LEVEL, TARGET, MagnetAction.KEEP, True))
    run.tick()
    run.send(status(run.commands()[-1].joints_rad), 1.0)
    assert run.ctl.arm_state is ArmState.HOLDING


def test_a_hold_freezes_beyond_the_tilt_limit():
    run = Run().booted()
    _holding(run)
    limit = run.ctl.settings.tilt_limit_rad
    for _ in range(30):
        run.attitude(roll=limit * 1.3)
    sent = len(run.commands())
    for _ in range(30):
        run.attitude(roll=limit * 1.3)
    assert "hold frozen: tilt limit" in run.texts()
    assert len(run.commands()) == sent


def test_a_hold_freezes_while_the_board_parks_without_a_reboot():
    run = Run().booted()
    _holding(run)
    q = run.commands()[-1].joints_rad
    parking = BoardStatus(q, (False,) * 3, MagnetState.OFF, (0, 0, 0), 0, 1, BoardFlags.PARKING)
    run.send(parking, 0.05)
    sent = len(run.commands())
    for k in range(30):
        run.attitude(roll=math.radians(6 * math.sin(k / 3)))
        if k % 5 == 0:
            run.send(parking)
    assert "hold frozen: board parking" in run.texts()
    assert len(run.commands()) == sent


def test_a_move_whose_direct_way_leaves_the_region_goes_by_park():
    run = Run().booted()
    run.send(
        MoveRequest(1, GCS, TargetFrame.BODY_FRD, (0.066, -0.081, 0.289), MagnetAction.KEEP, False)
    )
    run.tick()
    first = run.commands()[-1].joints_rad
    run.send(status(first), 3.0)
    assert run.last_state(1) is RequestState.DONE
    goal = (0.12, -0.141, 0.105)
    run.send(MoveRequest(2, GCS, TargetFrame.BODY_FRD, goal, MagnetAction.KEEP, False))
    run.tick()
    assert run.last_state(2) is RequestState.IN_PROGRESS
    via = run.commands()[-1].joints_rad
    assert path_violation(ARM, REGION, first, via) is None
    assert max(abs(a - b) for a, b in zip(via, ARM.park_rad, strict=True)) < 1e-9


def test_park_goes_home_a_joint_at_a_time_when_the_straight_way_leaves_the_region():
    q = (0.776, 0.658, -1.629)  # a safe pose, from which the straight way home is not
    assert REGION.pose_violation(*_pose_points(q)) is None
    assert path_violation(ARM, REGION, q, ARM.park_rad) is not None
    run = Run().booted(status(q))
    run.send(ParkRequest(1, GCS))
    run.tick()
    assert run.last_state(1) is RequestState.IN_PROGRESS
    first = run.commands()[-1].joints_rad
    assert first == (q[0], ARM.park_rad[1], q[2])  # joint 2 home first, the leg checked
    assert path_violation(ARM, REGION, q, first) is None


def test_park_is_refused_when_every_way_home_leaves_the_region():
    q = (-0.442, -0.164, 2.081)  # a safe pose, from which no way home a joint at a time is
    assert REGION.pose_violation(*_pose_points(q)) is None
    run = Run().booted(status(q))
    run.send(ParkRequest(1, GCS))
    run.tick()
    update = run.updates(1)[-1]
    assert update.refusal is Refusal.WORK_REGION
    assert update.text.startswith("park: no safe way home: on the way")
    assert run.commands() == []


def _pose_points(q):
    from payload_ctrl.kinematics import forward

    pose = forward(ARM, q)
    return pose.joint2, pose.joint3, pose.end_effector
