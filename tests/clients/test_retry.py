"""The ground tools' command retries (sans-I/O): what is sent again, when, and when it ends."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from payload_ctrl.ground.retry import (
    ACK_TIMEOUT_S,
    CONFIRMATION_MAX,
    STOP_RESEND_S,
    TRIES,
    CommandRetry,
    Send,
)
from payload_ctrl.mavlink.ids import MAV_CMD_DO_GRIPPER as GRIPPER
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_CONTROL as CONTROL
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_MOVE as MOVE
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_PARK as PARK
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_STOP as STOP

ARM = (1, 50)
JOG = (12.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.2)
IN_PROGRESS, ACCEPTED = 5, 0


def run_until(retry: CommandRetry, t0: float, t1: float, dt: float = 0.01) -> list[Send]:
    sends = []
    t = t0
    while t <= t1:
        sends += retry.due(t)[0]
        t += dt
    return sends


def test_an_unanswered_command_is_sent_the_same_with_confirmation_up_then_given_up():
    retry = CommandRetry()
    first = retry.send(0.0, ARM, MOVE, JOG)
    assert first == Send(ARM, MOVE, JOG, 0)
    again = []
    t = 0.0
    lapses = []
    while t < 10.0:
        sends, due_lapses = retry.due(t)
        again += [(round(t, 2), s) for s in sends]
        lapses += due_lapses
        t += 0.01
    assert [s.confirmation for _, s in again] == [1, 2]
    assert all(s.params == JOG and s.target == ARM for _, s in again)
    assert [t for t, _ in again] == pytest.approx([ACK_TIMEOUT_S, 2 * ACK_TIMEOUT_S], abs=0.02)
    (lapse,) = lapses
    assert lapse.given_up and lapse.sends == TRIES
    assert str(lapse) == "move: NO ANSWER after 3 sends, timed out"
    assert retry.in_flight() == [] and retry.next_due_s == math.inf


def test_in_progress_answers_keep_a_long_move_waiting_and_a_lost_final_answer_is_asked_again():
    retry = CommandRetry()
    retry.send(0.0, ARM, MOVE, JOG)
    for k in range(1, 40):  # 10 s of IN_PROGRESS every 0.25 s: nothing sent again
        assert retry.due(k * 0.25)[0] == []
        assert not retry.answered(k * 0.25, ARM, MOVE, IN_PROGRESS)
    # the final answer is lost: after the timeout the same command goes again, once
    sends = run_until(retry, 9.76, 9.75 + ACK_TIMEOUT_S + 0.05)
    assert [s.confirmation for s in sends] == [1]
    assert retry.answered(11.0, ARM, MOVE, ACCEPTED)  # the retry's answer is the move's own
    assert retry.in_flight() == []


def test_stop_is_sent_until_it_is_answered_and_its_failure_said_once():
    retry = CommandRetry()
    retry.send(0.0, ARM, STOP, ())
    sends, lapses = [], []
    t = 0.0
    while t < 150.0:
        due_sends, due_lapses = retry.due(t)
        sends += due_sends
        lapses += due_lapses
        t += 0.01
    assert 0.97 * 150.0 / STOP_RESEND_S <= len(sends) <= 150.0 / STOP_RESEND_S  # never given up
    assert [s.confirmation for s in sends][:3] == [1, 2, 3]
    assert sends[-1].confirmation == CONFIRMATION_MAX  # a uint8: it stays there
    (lapse,) = lapses
    assert not lapse.given_up and str(lapse) == "stop: NO ANSWER after 3 sends, still sending"
    assert retry.answered(150.0, ARM, STOP, ACCEPTED)
    assert run_until(retry, 150.0, 160.0) == []


def test_a_new_motion_command_ends_the_retries_of_the_one_before():
    """A MOVE sent again after a STOP (or a PARK) would start the arm again."""
    retry = CommandRetry()
    retry.send(0.0, ARM, MOVE, JOG)
    retry.send(0.0, ARM, GRIPPER, (0.0, 1.0))
    retry.send(0.0, ARM, CONTROL, (1.0,))
    retry.send(0.1, ARM, STOP, ())
    assert {s.command for s in retry.in_flight()} == {STOP, GRIPPER, CONTROL}
    retry.send(0.2, ARM, PARK, ())
    assert {s.command for s in retry.in_flight()} == {PARK, GRIPPER, CONTROL}
    retry.send(0.3, (2, 50), MOVE, JOG)  # another arm's motion is its own
    assert len(retry.in_flight(PARK)) == 1
    assert not retry.answered(0.4, (2, 50), PARK, ACCEPTED)  # not the arm it went to


def test_forgetting_an_arm_stops_everything_sent_to_it():
    retry = CommandRetry()
    retry.send(0.0, ARM, STOP, ())
    retry.send(0.0, (2, 50), CONTROL, (1.0,))
    assert [s.command for s in retry.forget(ARM)] == [STOP]
    assert [s.target for s in run_until(retry, 0.0, 1.5)] == [(2, 50)]


def test_bad_settings_are_refused():
    for timeout, tries in ((0.0, 3), (math.nan, 3), (math.inf, 3), (1.0, 0)):
        with pytest.raises(ValueError):
            CommandRetry(timeout, tries)


# an answer the arm gives at one step (its loss included): none, IN_PROGRESS or final
ANSWERS = st.sampled_from([None, None, IN_PROGRESS, ACCEPTED])


@given(
    command=st.sampled_from([MOVE, STOP, CONTROL, GRIPPER]),
    steps=st.lists(st.tuples(st.floats(0.001, 2.5), ANSWERS), max_size=60),
)
def test_any_pattern_of_lost_answers_ends_and_sends_within_the_bound(command, steps):
    """Whatever answers are lost: a command is never sent more than TRIES times in a row without
    an answer (an IN_PROGRESS counts as the first), never faster than its wait, ends at its
    final answer, and (STOP excepted) is never in flight longer than TRIES waits after the last
    word from the arm. The caller runs ``due`` when ``next_due_s`` comes, as the tools do."""
    retry = CommandRetry()
    wait = STOP_RESEND_S if command == STOP else ACK_TIMEOUT_S
    retry.send(0.0, ARM, command, ())
    log = {"last_send": 0.0, "last_word": 0.0, "in_a_row": 1, "ended": False}

    def due_until(t: float) -> None:
        while not log["ended"] and retry.next_due_s <= t:
            now = retry.next_due_s
            sends, lapses = retry.due(now)
            assert len(sends) <= 1
            if sends:
                assert now - log["last_send"] >= wait - 1e-9
                log["last_send"] = now
                log["in_a_row"] += 1
                assert command == STOP or log["in_a_row"] <= TRIES
            if any(lapse.given_up for lapse in lapses):
                assert command != STOP and not retry.in_flight()
                assert now - log["last_word"] <= TRIES * wait + 1e-9
                log["ended"] = True

    now = 0.0
    for dt, answer in steps:
        now += dt
        due_until(now)
        assert bool(retry.in_flight(command)) == (not log["ended"])
        if answer is not None and not log["ended"]:
            final = retry.answered(now, ARM, command, answer)
            assert final == (answer != IN_PROGRESS)
            log.update(ended=final, last_word=now, in_a_row=1)  # the arm has it
    due_until(now + 1000.0)
    assert log["ended"] == (command != STOP or not retry.in_flight())
