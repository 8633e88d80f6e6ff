"""Re-sends and pending frames at the edges: a board fault, a hold replaced by another, a stop or
an intercept's end while a hold's goal still waits for the wire."""

from __future__ import annotations

import math

from payload_ctrl.core.controller import Controller
from payload_ctrl.core.events import (
    BoardCommandOut,
    MagnetAction,
    MoveRequest,
    StatusText,
    StopRequest,
    TargetFrame,
    TargetRefused,
    TargetUpdate,
)
from tests.core.helpers import GCS, Run, status
from tests.settings import controller_settings

TARGET = (0.08, 0.02, 0.24)
OVERLOAD = (0, 0x20, 0)


def holding(run: Run) -> tuple[float, float, float]:
    """Move to TARGET with a level-frame hold and arrive: the hold runs; returns the goal."""
    run.level_flight()
    run.send(MoveRequest(1, GCS, TargetFrame.LEVEL, TARGET, MagnetAction.KEEP, True))
    run.tick()
    goal = run.commands()[-1].joints_rad
    run.send(status(goal), 1.0)
    assert any("holding" in t for t in run.texts())
    run.level_flight()  # fresh attitude again after the travel
    return goal


def lost_hold_goal(run: Run, goal: tuple[float, float, float]) -> BoardCommandOut:
    """The vehicle rolls: the hold sends a new goal, which the board never takes."""
    run.taken = False
    count = len(run.commands())
    for _ in range(60):
        run.attitude(roll=0.12)
        if len(run.commands()) > count:
            return run.commands()[-1]
    raise AssertionError("the hold sent no new goal")


def first_said(run: Run, text: str) -> float:
    """When a status text containing ``text`` first came out."""
    return min(at for at, o in run.outputs if isinstance(o, StatusText) and text in o.text)


def commands_after(run: Run, t: float) -> list[BoardCommandOut]:
    return [o for at, o in run.outputs if at > t and isinstance(o, BoardCommandOut)]


def test_a_holds_goal_is_not_re_sent_to_a_board_reporting_a_servo_fault():
    # the board reports an overload: FAULT, motion refused, the hold freezes and a stop would
    # send nothing; the hold's untaken goal must not be re-sent to the faulted servos either
    run = Run().booted()
    goal = holding(run)
    lost_hold_goal(run, goal)
    run.send(status(goal, errors=OVERLOAD), 0.01)
    fault_at = run.now
    for _ in range(40):
        run.attitude(roll=0.12, dt=0.02)
    assert any("board fault" in t for t in run.texts())
    assert commands_after(run, fault_at) == []


def test_a_replaced_holds_goal_is_not_re_sent_for_the_intercept_that_replaced_it():
    # a level hold's goal is lost; a streamed target then starts an intercept (a new hold) whose
    # own solve is refused (out of reach): the old hold's goal is no request's now
    run = Run().booted()
    goal = holding(run)
    old = lost_hold_goal(run, goal)
    t_vehicle = run.now - 90.0
    run.send(TargetUpdate(GCS, TargetFrame.LEVEL, (3.0, 0.0, 0.0), t_vehicle))
    assert any("intercepting" in t for t in run.texts())
    started = run.now
    for k in range(20):
        run.send(
            TargetUpdate(GCS, TargetFrame.LEVEL, (3.0, 0.0, 0.0), t_vehicle + 0.02 * (k + 1)), 0.02
        )
    assert any(isinstance(o, TargetRefused) for at, o in run.outputs if at >= started)
    assert old not in commands_after(run, started)


def slow_wire() -> Controller:
    """A wire slower than the hold's re-solve (300 baud: 0.63 s a frame): goals wait for it."""
    return Controller(controller_settings(baud=300))


def test_a_stop_on_a_faulted_board_leaves_no_hold_goal_waiting_for_the_wire():
    run = Run(ctl=slow_wire()).booted()
    goal = holding(run)
    for _ in range(100):
        run.attitude()  # the wire is free again
    for _ in range(60):
        run.attitude(roll=0.12)  # a goal goes out, the next waits for the wire
        if run.ctl._session.scheduler.pending is not None:
            break
    assert run.ctl._session.scheduler.pending is not None
    run.send(status(goal, errors=OVERLOAD), 0.0)
    run.send(StopRequest(2, GCS))
    stopped_at = run.now
    for _ in range(200):
        run.tick(0.01)
    assert commands_after(run, stopped_at) == []


def test_an_intercept_that_ended_sends_no_goal_left_waiting_for_the_wire():
    run = Run(ctl=slow_wire()).booted()
    run.level_flight(1.0)
    t_vehicle = run.now - 90.0
    point = (0.08, 0.02, 0.24)
    run.send(TargetUpdate(GCS, TargetFrame.LEVEL, point, t_vehicle))
    for k in range(40):
        run.attitude(roll=0.1 * math.sin(k / 10))
        run.send(TargetUpdate(GCS, TargetFrame.LEVEL, point, t_vehicle + 0.01 * (k + 1)))
    # target updates stop; the attitude keeps the hold re-solving until the intercept ends
    ended_at = None
    for k in range(200):
        waiting = run.ctl._session.scheduler.pending is not None
        run.attitude(roll=0.1 * math.sin(k / 10))
        if any("intercept ended" in t for t in run.texts()):
            ended_at = run.now
            assert waiting  # a goal waited for the wire as the intercept ended
            break
    assert ended_at is not None
    for _ in range(100):
        run.attitude()
    assert commands_after(run, ended_at) == []


def test_a_frozen_holds_goal_is_not_re_sent():
    # the vehicle tilts past the limit: the hold freezes (no new goal); its last, untaken goal
    # is not re-sent under the tilt either
    run = Run().booted()
    goal = holding(run)
    lost_hold_goal(run, goal)
    for _ in range(100):
        run.attitude(roll=0.8)
    assert commands_after(run, first_said(run, "hold frozen: tilt limit")) == []


def test_a_hold_sends_its_goal_again_once_the_untaken_one_was_given_up():
    # the hold's goal is never taken and its re-sends run out; in steady flight the hold wants
    # that same goal still: it must go out again, although it equals the one computed before
    # (the board never had it), not be spared as "already sent"
    run = Run().booted()
    goal = holding(run)
    lost_hold_goal(run, goal)
    for _ in range(400):
        run.attitude(roll=0.12)  # the estimate converges: the goal stops changing
    given_up_at = first_said(run, "re-sends")  # "did not take command N after 3 re-sends"
    given_up = [c for at, c in run.outputs if at <= given_up_at and isinstance(c, BoardCommandOut)][
        -1
    ]
    again = [
        c
        for c in commands_after(run, given_up_at)
        if c.seq != given_up.seq
        and max(abs(a - b) for a, b in zip(c.joints_rad, given_up.joints_rad, strict=True)) < 0.01
    ]
    assert again, "the hold never sent its goal again"


def test_seqs_wrap_from_0xfffe_to_0_and_a_re_send_at_the_wrap_keeps_its_seq():
    run = Run().booted(status(seq=0xFFFD))  # a board that took 0xFFFD from an earlier run
    run.taken = False
    run.send(MoveRequest(1, GCS, TargetFrame.BODY_FRD, TARGET, MagnetAction.KEEP, False))
    for _ in range(20):
        run.tick(0.02)
    assert {c.seq for c in run.commands()} == {0xFFFE}  # never 0xFFFF (NO_SEQ)
    assert len(run.commands()) >= 2  # re-sent at the wrap
    run.send(StopRequest(2, GCS))
    run.tick()
    assert run.commands()[-1].seq == 0
