"""Nothing moves without a live request: a board power cycle after a failed move, and a stalled
controller, over the real processes."""

from __future__ import annotations

import signal
import time

import pytest

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.recording import TO_BOARD
from payload_ctrl.board.protocol import ArmCommand, MagnetCommand, ParkCommand, Ping, Request
from sitl_scripts.ground_station import FRAME_BODY_FRD, MAV_CMD_PAYLOAD_MOVE, MAV_CMD_PAYLOAD_STOP
from tests.system.conftest import MakeSystem
from tests.system.harness import ARM_COMPID, joints_close, wait_for
from tests.system.test_faults import ST, in_control, move

pytestmark = pytest.mark.slow

ACCEPTED, FAILED = 0, 4


def test_a_board_power_cycle_after_a_failed_move_leaves_the_arm_parked(make_system: MakeSystem):
    system, gcs, obs = in_control(make_system)
    target = move(FRAME_BODY_FRD, (0.0, 0.1, 0.2))
    gcs.link.mav.command_long_send(1, ARM_COMPID, MAV_CMD_PAYLOAD_MOVE, 0, *target, 0.0)
    obs.wait_status("the arm MOVING", lambda s: s.arm_state == ST["MOVING"], 3.0)
    system.kill_board()  # power gone mid-move
    obs.wait_status("FAULT", lambda s: s.arm_state == ST["FAULT"], 3.0)
    failed = wait_for(
        "the move's final ACK",
        lambda: (a := gcs.ack(MAV_CMD_PAYLOAD_MOVE)) is not None and a.result == FAILED and a,
        5.0,
        lambda: gcs.pump(0.05),
    )
    assert failed.result == FAILED
    assert gcs.run("stop", MAV_CMD_PAYLOAD_STOP, ()).result == ACCEPTED

    restarted_at = time.time()
    system.start_board()  # power back: the firmware parks
    parked = obs.wait_status("PARKED", lambda s: s.arm_state == ST["PARKED"], 8.0)
    seen = len(obs.statuses)
    obs.pump(4.0)  # the old goal went out again about 3 s after the reconnect, once
    after = list(obs.statuses_since(seen))
    assert len(after) >= 30
    assert all(joints_close(s.joints, parked.joints) for s in after), "the arm moved by itself"
    assert all(s.arm_state == ST["PARKED"] for s in after)

    wait_for(
        "the recording",
        lambda: system.board_recorded_up_to(time.time() - 0.2),
        3.0,
        lambda: time.sleep(0.05),
    )
    written = system.commands_sent_between(restarted_at, time.time())
    assert written, "the reconnect's PING is recorded"
    assert all(isinstance(m, Request) for m in written), written  # no command
    assert not any(isinstance(m, ArmCommand | ParkCommand | MagnetCommand) for m in written)
    system.check_alive()


def test_a_stalled_controller_does_not_blame_the_board(make_system: MakeSystem):
    system, gcs, obs = in_control(make_system)
    gcs.link.mav.command_long_send(
        1, ARM_COMPID, MAV_CMD_PAYLOAD_MOVE, 0, *move(FRAME_BODY_FRD, (0.05, 0.0, 0.25)), 0.0
    )
    obs.wait_status("the arm MOVING", lambda s: s.arm_state == ST["MOVING"], 3.0)
    assert system.controller.proc is not None
    system.controller.proc.send_signal(signal.SIGSTOP)
    try:
        gcs.pump(3.0)  # the board finishes the move meanwhile (pumped: a full socket loses)
    finally:
        system.controller.proc.send_signal(signal.SIGCONT)
    done = wait_for(
        "the move's final ACK",
        lambda: (a := gcs.ack(MAV_CMD_PAYLOAD_MOVE)) is not None and a,
        5.0,
        lambda: gcs.pump(0.05),
    )
    assert done.result == ACCEPTED, done

    status = obs.fresh_status()
    assert status.flags & dialect.PAYLOAD_STATUS_FLAGS_BOARD_LINK_OK
    assert "board status lost" not in system.controller.stderr()
    system.check_alive()


def test_every_frame_written_to_the_board_is_recorded(make_system: MakeSystem):
    system, gcs, _ = in_control(make_system)
    for xyz in [(0.05, 0.0, 0.25), (0.0, 0.1, 0.2)]:
        assert gcs.run("move", MAV_CMD_PAYLOAD_MOVE, move(FRAME_BODY_FRD, xyz)).result == ACCEPTED
    assert system.controller.stop() == 0
    frames = [m for _, d, m in system.recorded_board() if d == TO_BOARD]
    assert isinstance(frames[0], Ping)  # the port's opening
    assert len([m for m in frames if isinstance(m, ArmCommand)]) >= 2
