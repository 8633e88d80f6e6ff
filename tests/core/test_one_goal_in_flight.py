"""A hold or an intercept sends its next goal only once the board has shown the last one taken
(docs/controller.md "From where"): its check then has one goal the servos may be turning to.
And a goal the controller never sent, which the servos turn to, holds every move back."""

import math
from dataclasses import replace

from payload_ctrl.core.events import (
    BoardCommandOut,
    BoardFlags,
    MagnetAction,
    MoveRequest,
    Refusal,
    RequestState,
    TargetFrame,
)
from tests.core.helpers import GCS, Run, status
from tests.core.test_resend_review import TARGET, holding, lost_hold_goal


def test_a_hold_sends_no_new_goal_while_its_last_is_not_shown_taken():
    run = Run().booted()
    goal = holding(run)
    untaken = lost_hold_goal(run, goal)  # the vehicle rolls on: the hold wants new goals
    sent_at = max(at for at, o in run.outputs if o is untaken)
    for k in range(10):  # 0.1 s of the roll changing, within the first re-send's wait
        run.attitude(roll=0.12 + 0.02 * k)
    after = [o for at, o in run.outputs if at > sent_at and isinstance(o, BoardCommandOut)]
    assert all(o.seq == untaken.seq for o in after), "only the untaken goal, re-sent"
    run.taken = True
    for _ in range(10):
        run.attitude(roll=0.2)
    newer = [o for at, o in run.outputs if at > sent_at and isinstance(o, BoardCommandOut)]
    assert any(o.seq != untaken.seq for o in newer), "shown taken, the next goal goes out"


def test_a_controller_started_while_the_servos_turn_moves_nothing_until_they_stand():
    """Its first STATUS shows them moving to a goal it never sent: no way from there can be
    checked, so a move waits (BUSY) until two STATUS show every servo at rest."""
    run = Run().booted(status(moving=(False, True, True)))
    assert any("before this controller started" in t for t in run.texts())
    run.send(MoveRequest(1, GCS, TargetFrame.BODY_FRD, TARGET, MagnetAction.KEEP, False))
    assert run.updates(1)[-1].refusal is Refusal.BUSY
    run.send(status(moving=(False, False, True)), 0.05)
    run.send(status(), 0.05)
    run.send(status(), 0.05)
    run.send(MoveRequest(2, GCS, TargetFrame.BODY_FRD, TARGET, MagnetAction.KEEP, False))
    assert run.last_state(2) is RequestState.IN_PROGRESS


def test_a_servo_silent_at_the_first_status_may_be_turning_too():
    """Its Moving bit reads 0 while it does not answer: no proof it stands."""
    silent = status(q=(0.0, math.nan, -1.5), moving=(False, False, False))
    run = Run().booted(replace(silent, flags=BoardFlags.SERVO_TIMEOUT))
    assert run.ctl._session.turning_unknown
