"""Where the core checks a new way from (``BoardSession.way_starts``): the measured pose, then the
goals the servos may still be turning to since that STATUS was measured."""

import math

from payload_ctrl.core.events import BoardRefusal, MagnetAction, OutputEvent
from payload_ctrl.core.refusals import Counters
from payload_ctrl.core.session import RELEASED_KEPT, BoardSession
from payload_ctrl.kinematics import default_arm
from payload_ctrl.kinematics.path import in_speed_units, servo_goal
from tests.core.helpers import PARK, status
from tests.settings import controller_settings

ARM = default_arm()
SPEEDS = (0.5, 0.5, 0.5)
GOALS = [(0.1 * k, math.radians(80), math.radians(-80)) for k in range(1, 6)]


def booted() -> tuple[BoardSession, list[OutputEvent]]:
    session = BoardSession(controller_settings(), Counters())
    out: list[OutputEvent] = []
    session.on_status(0.0, status(PARK, seq=0xFFFF), out)
    return session, out


def released(session: BoardSession, now: float, goal) -> int:
    """Send ``goal`` and let the wire take it; its seq."""
    seq = session.send(goal, SPEEDS, MagnetAction.KEEP, 1)
    assert session.poll(now) is not None
    return seq


def test_an_arm_at_rest_with_nothing_sent_starts_where_it_was_measured():
    session, _ = booted()
    assert session.way_starts().poses == (PARK,)


def test_a_goal_released_and_not_yet_shown_taken_is_a_start():
    session, _ = booted()
    released(session, 0.01, GOALS[0])
    assert session.way_starts().poses == (PARK, servo_goal(ARM, GOALS[0]))


def test_a_status_keeps_the_goal_the_board_took_and_those_after_it():
    session, out = booted()
    seqs = [released(session, 0.01 * (k + 1), g) for k, g in enumerate(GOALS)]
    measured = GOALS[1]
    session.on_status(0.1, status(measured, moving=(True, False, False), seq=seqs[3]), out)
    # the board read its servos after it wrote GOALS[3]: the goals before it are behind them
    assert session.way_starts().poses == (
        measured,
        servo_goal(ARM, GOALS[3]),
        servo_goal(ARM, GOALS[4]),
    )
    assert session.arm_goal_in_flight(), "GOALS[4] is not shown taken"


def test_a_magnet_command_shown_taken_trims_the_arm_goals_released_before_it():
    session, out = booted()
    released(session, 0.01, GOALS[0])
    released(session, 0.02, GOALS[1])
    session.send_magnet(MagnetAction.GRAB, 1)
    magnet_seq = session.poll(0.03)
    assert magnet_seq is not None
    released(session, 0.04, GOALS[2])
    session.on_status(0.1, status(GOALS[1], seq=magnet_seq.seq), out)
    assert session.way_starts().poses == (
        GOALS[1],
        servo_goal(ARM, GOALS[1]),
        servo_goal(ARM, GOALS[2]),
    ), "the board's goal stays, and the one after the magnet"


def test_servos_on_their_goal_may_be_nowhere_else():
    session, out = booted()
    seq = released(session, 0.01, GOALS[0])
    there = servo_goal(ARM, GOALS[0])
    session.on_status(0.1, status(there, moving=(True, False, False), seq=seq), out)
    starts = session.way_starts()
    assert starts.reach_box(starts.first_cell()) == (there, there)


def test_a_refused_goal_is_no_start_and_a_reboot_leaves_the_park_pose_the_one():
    session, out = booted()
    refused = released(session, 0.01, GOALS[0])
    released(session, 0.02, GOALS[1])
    session.on_refusal(BoardRefusal(refused, 1), out)
    assert session.way_starts().poses == (PARK, servo_goal(ARM, GOALS[1]))
    session.on_status(0.1, status(GOALS[0], seq=0xFFFF, boot=2), out)
    assert session.way_starts().poses == (GOALS[0], servo_goal(ARM, PARK)), "the firmware parks"
    session.on_status(0.15, status(PARK, seq=0xFFFF, boot=2), out)
    session.on_status(0.2, status(PARK, seq=0xFFFF, boot=2), out)
    assert session.way_starts().poses == (PARK,)


def test_after_a_loss_the_goals_the_servos_were_turning_to_are_still_starts():
    session, out = booted()
    seq = released(session, 0.01, GOALS[0])
    moving = (True, True, True)
    session.on_status(0.05, status(PARK, moving=moving, seq=seq), out)
    assert session.check_lost(1.0, out), "no STATUS for longer than the timeout"
    session.on_status(1.0, status(GOALS[1], moving=moving, seq=seq), out)
    assert servo_goal(ARM, GOALS[0]) in session.way_starts().poses, "no watchdog: it goes on there"


def test_a_silent_servo_is_not_taken_for_servos_at_rest():
    session, out = booted()
    seq = released(session, 0.01, GOALS[0])
    silent = (GOALS[1][0], GOALS[1][1], math.nan)  # its Moving bit reads 0 while it is silent
    session.on_status(0.05, status(silent, seq=seq), out)
    session.on_status(0.1, status(silent, seq=seq), out)
    assert servo_goal(ARM, GOALS[0]) in session.way_starts().poses


def test_a_board_that_never_shows_a_command_taken_keeps_only_the_latest_goals():
    session, out = booted()
    goals = [(0.02 * k, math.radians(80), math.radians(-80)) for k in range(1, 30)]
    for k, goal in enumerate(goals):
        released(session, 0.01 * (k + 1), goal)
        session.on_status(0.01 * (k + 1), status(PARK, seq=0xFFFF), out)
    starts = session.way_starts().poses
    assert starts[0] == PARK and starts[-1] == servo_goal(ARM, goals[-1])
    assert len(starts) == 1 + RELEASED_KEPT


def test_a_goal_is_in_flight_until_a_status_shows_it_taken_or_the_board_refuses_it():
    session, out = booted()
    assert not session.arm_goal_in_flight()
    first = released(session, 0.01, GOALS[0])
    assert session.arm_goal_in_flight()
    session.on_status(0.03, status(PARK, moving=(True, True, True), seq=first), out)
    assert not session.arm_goal_in_flight()
    second = released(session, 0.04, GOALS[1])
    session.send_magnet(MagnetAction.GRAB, 1)
    assert session.poll(0.05) is not None
    session.on_status(0.06, status(PARK, moving=(True, True, True), seq=first), out)
    assert session.arm_goal_in_flight()
    session.on_refusal(BoardRefusal(second, 1), out)
    assert not session.arm_goal_in_flight(), "a magnet command turns no servo"


def test_servos_standing_still_after_their_goal_landed_start_where_they_stand():
    session, out = booted()
    seq = released(session, 0.01, GOALS[0])
    beside = (GOALS[0][0], GOALS[0][1] - math.radians(1.2), GOALS[0][2])  # drooped 4 ticks
    session.on_status(0.1, status(beside, seq=seq), out)
    assert session.way_starts().poses == (beside, servo_goal(ARM, GOALS[0]))
    session.on_status(0.15, status(beside, seq=seq), out)
    assert session.way_starts().poses == (beside,)
    session.send_magnet(MagnetAction.RELEASE, 1)
    magnet = session.poll(0.2)
    assert magnet is not None
    session.on_status(0.25, status(beside, seq=magnet.seq), out)
    session.on_status(0.3, status(beside, seq=magnet.seq), out)
    assert session.way_starts().poses == (beside,), "a magnet command turns no servo"


def test_each_goal_turned_to_keeps_the_speeds_it_was_sent_with_in_whole_units():
    session, out = booted()
    released(session, 0.01, GOALS[0])
    (turning,) = session.way_starts().turning
    assert turning.speeds == tuple(in_speed_units(v) for v in SPEEDS)
    session.on_status(0.05, status(PARK, seq=0xFFFF, boot=2), out)  # a reboot: the firmware parks
    (parking,) = session.way_starts().turning
    assert parking.goal == servo_goal(ARM, PARK) and parking.speeds is None


def test_a_new_calibration_re_reads_the_goals_turned_to_from_the_same_ticks():
    from dataclasses import replace

    session, _ = booted()
    released(session, 0.01, GOALS[0])
    ticks_before = [
        j.goal_tick(q) for j, q in zip(ARM.joints, session.way_starts().poses[1], strict=True)
    ]
    shifted = ARM.with_joint(0, zero_tick=ARM.joints[0].zero_tick + 100)
    session.reconfigure(replace(session.settings, arm=shifted))
    start = session.way_starts().poses[1]
    assert [j.goal_tick(q) for j, q in zip(shifted.joints, start, strict=True)] == ticks_before
