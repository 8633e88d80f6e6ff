"""Faults over the real system: the board killed and restarted mid-move, the attitude stream
stopped, the ground station gone, and corrupt bytes on the UART."""

from __future__ import annotations

import re
import time

import pytest

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.recording import FROM_BOARD, TO_BOARD
from payload_ctrl.board.protocol import ArmCommand, MagnetOp, MagnetReport
from payload_ctrl.board.reports import StatusReport
from sitl_scripts.ground_station import (
    FRAME_BODY_FRD,
    FRAME_LEVEL,
    MAGNET_GRAB,
    MAGNET_KEEP,
    MAV_CMD_PAYLOAD_CONTROL,
    MAV_CMD_PAYLOAD_MOVE,
)
from tests.system.conftest import MakeSystem
from tests.system.harness import (
    ARM_COMPID,
    Observer,
    RunningSystem,
    Station,
    joints_close,
    magnet_ops,
    wait_for,
)

pytestmark = pytest.mark.slow

ACCEPTED, DENIED = 0, 2
ST = {name: i for i, name in enumerate(["BOOTING", "PARKED", "IDLE", "MOVING", "HOLDING", "FAULT"])}
MAG_ON = dialect.PAYLOAD_MAGNET_STATE_ON
MAV_CMD_SET_MESSAGE_INTERVAL = 511
ATTITUDE, ATTITUDE_QUATERNION = 30, 31


def move(
    frame: int, xyz: tuple[float, float, float], magnet: int = MAGNET_KEEP
) -> tuple[float, ...]:
    """MAV_CMD_PAYLOAD_MOVE parameters 1-7."""
    return (frame, magnet, 0, 0, *xyz)


def in_control(
    make_system: MakeSystem, board_flags: tuple[str, ...] = ()
) -> tuple[RunningSystem, Station, Observer]:
    """A running system whose ground station has taken control, and an observer."""
    system = make_system(board_flags)
    gcs, obs = system.gcs, system.observer()
    assert gcs is not None
    assert gcs.run("control", MAV_CMD_PAYLOAD_CONTROL, (1.0,)).result == ACCEPTED
    return system, gcs, obs


def test_board_killed_mid_move_faults_then_recovers_with_the_magnet_unchanged(
    make_system: MakeSystem,
):
    system, gcs, obs = in_control(make_system)
    grab = gcs.run(
        "grab", MAV_CMD_PAYLOAD_MOVE, move(FRAME_BODY_FRD, (0.05, 0.0, 0.25), MAGNET_GRAB)
    )
    assert grab.result == ACCEPTED
    obs.wait_status("the magnet ON", lambda s: s.magnet_state == MAG_ON, 0.5)
    time.sleep(0.15)  # the emulator keeps its state file every 0.05 s

    # a long move, and the board goes away in the middle of it
    target = move(FRAME_BODY_FRD, (0.0, 0.1, 0.2))
    gcs.link.mav.command_long_send(1, ARM_COMPID, MAV_CMD_PAYLOAD_MOVE, 0, *target, 0.0)
    obs.wait_status("the arm MOVING", lambda s: s.arm_state == ST["MOVING"], 3.0)
    system.kill_board()
    killed_at = time.time()
    fault = obs.wait_status("FAULT", lambda s: s.arm_state == ST["FAULT"], 3.0)
    assert not fault.flags & dialect.PAYLOAD_STATUS_FLAGS_BOARD_LINK_OK

    def move_answer() -> object:
        ack = gcs.ack(MAV_CMD_PAYLOAD_MOVE)
        return ack if ack is not grab else None

    failed = wait_for("the move's final ACK", move_answer, 5.0, lambda: gcs.pump(0.05))
    assert failed.result == 4  # FAILED
    system.check_alive("controller", "vehicle")  # the controller lives on without its board

    system.start_board()
    back = obs.wait_status("recovery", lambda s: s.arm_state in (ST["PARKED"], ST["IDLE"]), 8.0)
    assert back.magnet_state == MAG_ON
    assert back.flags & dialect.PAYLOAD_STATUS_FLAGS_BOARD_LINK_OK
    wait_for(
        "the mirror to say ON",
        lambda: gcs.arm_state in ("PARKED", "IDLE") and gcs.magnet_state == "ON",
        3.0,
        lambda: gcs.pump(0.05),
    )
    # the arm works again, and still holds the load
    again = gcs.run("again", MAV_CMD_PAYLOAD_MOVE, move(FRAME_BODY_FRD, (0.05, 0.0, 0.25)))
    assert again.result == ACCEPTED
    assert obs.fresh_status().magnet_state == MAG_ON

    system.assert_recorded(gcs)
    board = system.recorded_board()
    ops = [
        op
        for op in magnet_ops([m for _, d, m in board if d == TO_BOARD])
        if op is not MagnetOp.KEEP
    ]
    assert ops == [MagnetOp.GRAB]  # nothing but the one grab ever touched the magnet
    after = [m for t, d, m in board if t > killed_at and d == FROM_BOARD]
    statuses = [m for m in after if isinstance(m, StatusReport)]
    assert statuses and all(s.magnet is MagnetReport.ON for s in statuses)
    # the dying board's last frames may still be read after the kill (a loaded CPU reads
    # them late), then only the same board (its flash) booted a second time
    boots = [s.boot_count for s in statuses]
    assert boots == sorted(boots) and set(boots) <= {1, 2} and boots[-1] == 2


def test_attitude_stream_stopped_refuses_level_moves_and_body_moves_still_work(
    make_system: MakeSystem,
):
    system, gcs, obs = in_control(make_system)
    vehicle = (1, 1)

    def set_interval(msg_id: int, interval_us: float) -> None:
        gcs.target, arm = vehicle, gcs.target
        try:
            ack = gcs.run("interval", MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, interval_us))
        finally:
            gcs.target = arm
        assert ack is not None and ack.result == ACCEPTED

    set_interval(ATTITUDE, -1.0)
    set_interval(ATTITUDE_QUATERNION, -1.0)
    stale = obs.wait_status(
        "the attitude stale",
        lambda s: not s.flags & dialect.PAYLOAD_STATUS_FLAGS_ATTITUDE_OK,
        3.0,
    )
    assert stale.attitude_age_ms >= 500
    t0 = time.time()
    level = gcs.run("level", MAV_CMD_PAYLOAD_MOVE, move(FRAME_LEVEL, (0.10, 0.0, 0.25)))
    assert level.result == DENIED
    assert level.result_param2 == dialect.PAYLOAD_REFUSAL_STALE_ATTITUDE
    t1 = time.time()
    body = gcs.run("body", MAV_CMD_PAYLOAD_MOVE, move(FRAME_BODY_FRD, (0.05, 0.0, 0.25)))
    assert body.result == ACCEPTED
    wait_for(
        "the recording", lambda: system.board_recorded_up_to(t1), 3.0, lambda: time.sleep(0.05)
    )
    assert system.commands_sent_between(t0, t1) == []

    set_interval(ATTITUDE, 0.0)  # the autopilot's default rate again
    obs.wait_status(
        "the attitude fresh", lambda s: s.flags & dialect.PAYLOAD_STATUS_FLAGS_ATTITUDE_OK, 3.0
    )
    level = gcs.run("level again", MAV_CMD_PAYLOAD_MOVE, move(FRAME_LEVEL, (0.10, 0.0, 0.25)))
    assert (level.result, level.result_param2) == (ACCEPTED, 0)
    system.check_alive()
    system.assert_recorded(gcs)


def test_ground_station_gone_the_process_runs_on_nothing_moves_and_control_lapses(
    make_system: MakeSystem,
):
    system, gcs, obs = in_control(make_system)
    assert (
        gcs.run("move", MAV_CMD_PAYLOAD_MOVE, move(FRAME_BODY_FRD, (0.05, 0.0, 0.25))).result
        == ACCEPTED
    )
    gcs.close()  # gone: no more heartbeats, nothing answered
    gone_at = time.time()
    obs.pump(0.5)  # the servos settle the last fraction of a degree
    first = obs.fresh_status()
    assert (first.controller_sysid, first.controller_compid) == (255, 190)
    lapsed = obs.wait_status("control to lapse", lambda s: s.controller_sysid == 0, 13.0)
    assert joints_close(lapsed.joints, first.joints)
    assert all(joints_close(s.joints, first.joints) for s in obs.statuses[-50:])
    assert all(s.arm_state == ST["IDLE"] for s in obs.statuses[-50:])
    t1 = time.time()
    wait_for("the recording", lambda: system.board_recorded_up_to(t1), 3.0, lambda: obs.pump(0.05))
    assert system.commands_sent_between(gone_at, t1) == []
    system.check_alive()
    # someone else can take control now, without taking over
    other = system.station(sysid=254, compid=190, second_link=True)
    other.target = (1, ARM_COMPID)
    assert other.run("control", MAV_CMD_PAYLOAD_CONTROL, (1.0,)).result == ACCEPTED
    system.assert_recorded(gcs)
    system.assert_recorded(other)


def test_corrupt_uart_bytes_are_counted_and_the_arm_still_works(make_system: MakeSystem):
    system, gcs, _ = in_control(make_system, ("--corrupt-rate", "0.003", "--seed", "3"))
    for xyz in [(0.05, 0.0, 0.25), (0.0, 0.1, 0.2), (0.05, 0.0, 0.25)]:
        ack = gcs.run("move", MAV_CMD_PAYLOAD_MOVE, move(FRAME_BODY_FRD, xyz))
        assert ack is not None and ack.result == ACCEPTED
    system.check_alive()
    assert system.controller.stop() == 0  # a clean stop; its exit summary says what was dropped
    logged = re.findall(
        r"board link dropped (\d+) frames \((\d+) bad checksum", system.controller.stderr()
    )
    assert logged, system.controller.stderr()
    dropped, bad_checksum = (int(v) for v in logged[-1])
    assert dropped > 0 and bad_checksum > 0
    assert system.damaged_board_frames() == dropped  # the recording has the bytes as they came
    system.assert_recorded(gcs)
    sent = [m for _, d, m in system.recorded_board() if d == TO_BOARD]
    assert len([m for m in sent if isinstance(m, ArmCommand)]) >= 3
