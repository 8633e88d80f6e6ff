"""What the core sends after a lost frame, a reconnect and a reboot: only what a live request
wants now, re-sent with the same seq; nothing from before; seqs that follow the board's."""

from __future__ import annotations

import math

from payload_ctrl.core.events import (
    NO_SEQ,
    BoardCommandOut,
    MagnetAction,
    MagnetCommandOut,
    MagnetRequest,
    MagnetState,
    MoveRequest,
    RequestState,
    StopRequest,
    TargetFrame,
)
from tests.core.helpers import GCS, PARK, Run, status
from tests.settings import controller_settings

TARGET = (0.08, 0.02, 0.24)


def move(rid: int = 1, magnet: MagnetAction = MagnetAction.KEEP, hold: bool = False) -> MoveRequest:
    frame = TargetFrame.LEVEL if hold else TargetFrame.BODY_FRD
    return MoveRequest(rid, GCS, frame, TARGET, magnet, hold)


def board_commands(run: Run) -> list[BoardCommandOut | MagnetCommandOut]:
    return [o for _, o in run.outputs if isinstance(o, BoardCommandOut | MagnetCommandOut)]


def lossy_move(run: Run) -> BoardCommandOut:
    """A move whose ARM_COMMAND the board never takes (its STATUS keeps last_seq NO_SEQ)."""
    run.taken = False
    run.send(move())
    run.tick()
    return run.commands()[-1]


def test_a_lost_command_is_re_sent_with_the_same_seq_while_its_move_is_live():
    run = Run().booted()
    first = lossy_move(run)
    for _ in range(30):
        run.tick(0.02)
    sent = run.commands()
    assert len(sent) >= 2 and all(c == first for c in sent)  # the same frame, the same seq
    assert run.ctl.status(run.now).commands_resent == len(sent) - 1
    # the board takes it: no more re-sends
    run.taken = True
    run.send(status(PARK, moving=(True, True, True)), 0.01)
    count = len(run.commands())
    for _ in range(30):
        run.tick(0.02)
    assert len(run.commands()) == count
    assert run.last_state(1) is RequestState.IN_PROGRESS


def test_re_sends_stop_at_their_limit_and_the_move_then_times_out():
    settings = controller_settings(max_resends=2)
    from payload_ctrl.core.controller import Controller

    run = Run(ctl=Controller(settings)).booted()
    first = lossy_move(run)
    for _ in range(400):
        run.tick(0.02)
    assert run.commands() == [first] * 3
    assert any("did not take command" in t for t in run.texts())
    assert run.last_state(1) is RequestState.FAILED


def test_nothing_is_re_sent_once_its_request_has_ended():
    run = Run().booted()
    lossy_move(run)
    run.tick(0.02)
    run.send(StopRequest(2, GCS))  # the stop's own goal is now the one wanted
    run.tick()
    stop_goal = run.commands()[-1]
    assert stop_goal.joints_rad == PARK
    for _ in range(30):
        run.tick(0.02)
    after_stop = run.commands()[run.commands().index(stop_goal) :]
    assert after_stop and all(c == stop_goal for c in after_stop)  # never the move's again


def test_a_lost_magnet_frame_is_re_sent_only_while_its_request_runs():
    run = Run().booted()
    run.taken = False
    run.send(MagnetRequest(1, GCS, MagnetAction.GRAB))
    run.tick()
    for _ in range(10):
        run.tick(0.02)
    grabs = run.magnet_commands()
    assert len(grabs) >= 2 and len({c.seq for c in grabs}) == 1
    run.send(StopRequest(2, GCS))
    count = len(run.magnet_commands())
    for _ in range(30):
        run.tick(0.02)
    assert len(run.magnet_commands()) == count  # the grab's request is over: never again


def test_after_a_reboot_nothing_computed_before_is_sent():
    # a hold re-solves at 20 Hz; the board reboots (it parks): the hold ends, the pending goal
    # is forgotten, and no frame goes out until a new request.
    run = Run().booted()
    run.level_flight()
    run.send(move(hold=True))
    run.tick()
    goal = run.commands()[-1]
    run.send(status(goal.joints_rad), 1.0)
    for k in range(10):
        run.attitude(roll=math.radians(5 * math.sin(k)))
    before = len(board_commands(run))
    run.send(status(PARK, boot=2, seq=NO_SEQ))
    run.attitude(roll=0.05)
    for _ in range(100):
        run.attitude(roll=0.03)
        run.tick(0.02)
    assert len(board_commands(run)) == before
    assert any("hold ended" in t for t in run.texts())


def test_after_the_board_is_lost_and_back_nothing_is_sent_without_a_request():
    run = Run().booted()
    cmd = lossy_move(run)
    run.silence_board()
    for _ in range(60):
        run.tick(0.02)  # the board is lost: the move fails
    assert run.last_state(1) is RequestState.FAILED
    run.send(StopRequest(2, GCS))
    count = len(board_commands(run))
    run.taken = True
    run.send(status(PARK), 0.01)  # back, same boot
    for _ in range(100):
        run.tick(0.02)
    assert len(board_commands(run)) == count
    assert cmd not in board_commands(run)[count:]


def test_the_first_seq_follows_the_boards_last_seq():
    # a controller restarted beside a running board: the board took seq 37 from the last run,
    # so a new 37 would read as a re-send. The core starts after it.
    run = Run().booted(status(PARK, seq=37))
    run.send(move())
    run.tick()
    assert run.commands()[-1].seq == 38


def test_a_magnet_request_after_a_reconnect_is_sent_fresh():
    run = Run().booted()
    run.send(MagnetRequest(1, GCS, MagnetAction.GRAB))
    run.tick()
    run.send(status(PARK, magnet=MagnetState.ON), 1.2)
    assert run.last_state(1) is RequestState.DONE
    grabs = run.magnet_commands()
    assert len(grabs) == 1


def test_a_magnet_frame_still_waiting_for_the_wire_dies_with_its_request():
    # a stop's goal has just taken the wire; a grab is asked at once (its frame waits 1.65 ms
    # for the wire), and a servo error fails the grab before the wire is free: the grab's frame
    # must never go out
    run = Run().booted()
    run.send(StopRequest(1, GCS))
    run.send(MagnetRequest(2, GCS, MagnetAction.GRAB))
    assert run.last_state(2) is RequestState.IN_PROGRESS
    assert run.magnet_commands() == []  # waiting for the wire
    run.send(status(PARK, errors=(0, 0x20, 0)), 0.0005)
    assert run.last_state(2) is RequestState.FAILED
    for _ in range(20):
        run.tick(0.01)
    assert run.magnet_commands() == []


def test_a_command_the_board_refused_is_not_sent_again_from_the_wire_queue():
    """The board refuses a stop's goal while the re-send of that seq waits for a slow wire: the
    re-send never goes out (it would be tracked and re-sent afresh, a refused frame again)."""
    from payload_ctrl.core.controller import Controller
    from payload_ctrl.core.events import BoardRefusal

    settings = controller_settings()
    slow = controller_settings(baud=round(settings.command_frame_bytes * 10 / 0.3))  # 0.3 s/frame
    run = Run(ctl=Controller(slow)).booted()
    run.taken = False
    run.send(StopRequest(1, GCS))
    first = run.commands()[-1]
    for _ in range(10):  # 0.2 s: the re-send is due (0.15 s) and waits for the wire (0.3 s)
        run.tick(0.02)
    assert run.commands() == [first], "the re-send is still waiting for the wire"
    run.send(BoardRefusal(first.seq, 4))
    for _ in range(50):
        run.tick(0.02)
    assert run.commands() == [first], "a refused command went out again"
