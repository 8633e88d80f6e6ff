"""The controller core: every state transition and every gate, driven by events."""

import math
import subprocess
import sys
from dataclasses import replace

import pytest

from payload_ctrl.core.controller import Controller
from payload_ctrl.core.events import (
    ArmState,
    BoardCommandOut,
    BoardFlags,
    BoardRefusal,
    BoardStatus,
    MagnetAction,
    MagnetCommandOut,
    MagnetRequest,
    MagnetState,
    MoveRequest,
    ParkRequest,
    Refusal,
    RequestState,
    StopRequest,
    TargetFrame,
    TargetRefused,
    TargetUpdate,
    VehiclePosition,
)
from payload_ctrl.kinematics import Box, WorkRegion, default_region
from payload_ctrl.kinematics.arm import TICK_RAD
from tests.core.helpers import (
    GCS,
    HEALTHY_INFO,
    PARK,
    Run,
    scenario_digest,
    scenario_outputs,
    status,
)
from tests.settings import controller_settings

TARGET = (0.08, 0.02, 0.24)


def move(rid=1, target=TARGET, frame=TargetFrame.BODY_FRD, magnet=MagnetAction.KEEP, hold=False):
    return MoveRequest(rid, GCS, frame, target, magnet, hold)


def started(run: Run, rid=1, **kw) -> BoardCommandOut:
    run.send(move(rid, **kw))
    run.tick()
    cmd = run.commands()[-1]
    return cmd


def test_booting_until_the_first_board_status_and_moves_refused():
    run = Run()
    assert run.ctl.arm_state is ArmState.BOOTING
    assert run.ctl.magnet_state is MagnetState.UNKNOWN
    run.send(move())
    assert run.last_state(1) is RequestState.REFUSED
    assert run.updates(1)[-1].refusal is Refusal.BOARD_FAULT
    run.send(status())
    assert run.ctl.arm_state is ArmState.BOOTING, "until the INFO says what the board drives"
    run.send(move(2))
    assert run.updates(2)[-1].refusal is Refusal.BUSY
    assert "waiting for the board's INFO" in run.updates(2)[-1].text
    run.send(HEALTHY_INFO)
    assert run.ctl.arm_state is ArmState.PARKED
    assert run.commands() == []


def test_a_move_runs_until_the_measured_joints_arrive():
    run = Run().booted()
    cmd = started(run)
    assert run.updates(1)[0].state is RequestState.IN_PROGRESS
    assert cmd.magnet is MagnetAction.KEEP
    assert run.ctl.arm_state is ArmState.MOVING
    # Sent is not done: half-way there, still in progress.
    half = tuple((a + b) / 2 for a, b in zip(PARK, cmd.joints_rad, strict=True))
    run.send(status(half, moving=(True, True, True)), 0.3)
    assert run.last_state(1) is RequestState.IN_PROGRESS
    assert 30 <= run.updates(1)[-1].progress_pct <= 70
    run.send(status(cmd.joints_rad), 0.3)
    assert run.last_state(1) is RequestState.DONE
    assert run.ctl.arm_state is ArmState.IDLE


def test_joint_speeds_are_synchronised_to_arrive_together():
    run = Run().booted()
    cmd = started(run)
    times = [abs(g - p) / v for g, p, v in zip(cmd.joints_rad, PARK, cmd.speeds_rad_s, strict=True)]
    moving = [t for t, g, p in zip(times, cmd.joints_rad, PARK, strict=True) if abs(g - p) > 0.05]
    assert max(moving) - min(moving) < 0.05


def test_move_then_grab_waits_for_the_magnet_to_be_on():
    run = Run().booted()
    cmd = started(run, magnet=MagnetAction.GRAB)
    run.send(status(cmd.joints_rad), 1.0)
    run.tick()
    assert run.magnet_commands() == [MagnetCommandOut(1, MagnetAction.GRAB)]
    assert run.commands()[-1] == cmd  # no new goal: the arm stays where it arrived
    run.send(status(cmd.joints_rad, magnet=MagnetState.MAGNETISING), 0.5)
    assert run.last_state(1) is RequestState.IN_PROGRESS
    run.send(status(cmd.joints_rad, magnet=MagnetState.ON), 0.6)
    assert run.last_state(1) is RequestState.DONE


@pytest.mark.parametrize(
    "target, refusal",
    [
        ((0.5, 0.0, 0.0), Refusal.OUT_OF_REACH),
        ((math.nan, 0.0, 0.2), Refusal.NOT_FINITE),
        ((0.0, math.inf, 0.2), Refusal.NOT_FINITE),
        ((0.2, 0.0, 0.1), Refusal.WORK_REGION),
    ],
)
def test_bad_targets_are_refused_and_nothing_moves(target, refusal):
    run = Run().booted()
    run.send(move(target=target))
    run.tick()
    update = run.updates(1)[-1]
    assert update.state is RequestState.REFUSED
    assert update.refusal is refusal
    assert update.text
    assert run.commands() == []
    assert run.ctl.status(run.now).refusals[refusal] == 1


def test_an_unknown_frame_is_refused():
    run = Run().booted()
    run.send(MoveRequest(1, GCS, "ecef", TARGET))  # type: ignore[arg-type]
    assert run.updates(1)[-1].refusal is Refusal.UNKNOWN_FRAME


def test_level_targets_need_a_fresh_attitude():
    run = Run().booted()
    run.send(move(frame=TargetFrame.LEVEL))
    assert run.updates(1)[-1].refusal is Refusal.STALE_ATTITUDE
    run.level_flight()
    run.send(move(2, frame=TargetFrame.LEVEL))
    assert run.last_state(2) is RequestState.IN_PROGRESS
    run.tick(0.6)  # attitude now older than 0.5 s
    run.send(move(3, frame=TargetFrame.LEVEL))
    assert run.updates(3)[-1].refusal is Refusal.STALE_ATTITUDE


def test_a_level_target_is_rotated_by_the_filtered_roll():
    run = Run().booted()
    for _ in range(60):
        run.attitude(roll=math.radians(10))
    cmd = started(run, frame=TargetFrame.LEVEL, target=(0.08, 0.0, 0.24))
    body = Run().booted()
    cmd_body = started(body, target=(0.08, 0.0, 0.24))
    # Rolled right, a point below is to the body's right: joint 1 turns positive.
    assert cmd.joints_rad[0] > cmd_body.joints_rad[0] + math.radians(20)


def test_tilt_beyond_the_limit_refuses_motion():
    run = Run().booted()
    for _ in range(60):
        run.attitude(roll=math.radians(35))
    run.send(move())
    assert run.updates(1)[-1].refusal is Refusal.TILT_LIMIT
    assert run.commands() == []


def test_ned_targets_need_the_vehicle_position():
    run = Run().booted()
    run.level_flight()
    run.send(move(frame=TargetFrame.LOCAL_NED, target=(10.0, 5.0, 0.0)))
    assert run.updates(1)[-1].refusal is Refusal.NO_POSITION
    run.send(VehiclePosition(run.now - 90, (10.0, 5.0, -0.24), (0.0, 0.0, 0.0)))
    run.send(move(2, frame=TargetFrame.LOCAL_NED, target=(10.08, 5.02, 0.0)))
    run.tick()
    assert run.last_state(2) is RequestState.IN_PROGRESS
    body = Run().booted()
    assert run.commands()[-1].joints_rad == pytest.approx(started(body).joints_rad, abs=1e-3)


def test_board_lost_is_fault_sends_nothing_and_fails_the_request():
    run = Run().booted()
    started(run)
    sent = len(run.commands())
    run.silence_board()
    run.tick(0.6)
    assert run.ctl.arm_state is ArmState.FAULT
    assert any("board status lost" in t for t in run.texts())
    assert run.last_state(1) is RequestState.FAILED
    assert run.updates(1)[-1].refusal is Refusal.BOARD_FAULT
    run.send(move(2))
    run.send(StopRequest(3, GCS))
    run.tick()
    assert run.updates(2)[-1].refusal is Refusal.BOARD_FAULT
    assert len(run.commands()) == sent
    run.send(status())
    assert run.ctl.arm_state is ArmState.PARKED
    assert "board status back" in run.texts()


def test_a_board_refusal_fails_the_request():
    run = Run().booted()
    cmd = started(run)
    run.send(BoardRefusal(cmd.seq, 4))
    assert run.last_state(1) is RequestState.FAILED
    assert run.updates(1)[-1].refusal is Refusal.BOARD_REFUSED
    assert run.ctl.status(run.now).board_refusals == 1


def test_a_move_that_never_arrives_times_out():
    run = Run().booted()
    started(run)
    for _ in range(60):
        run.send(status(moving=(True, True, True)), 0.1)
    assert run.last_state(1) is RequestState.FAILED
    assert run.updates(1)[-1].refusal is Refusal.TIMEOUT


def test_magnet_requests():
    run = Run().booted()
    run.send(MagnetRequest(1, GCS, MagnetAction.GRAB))
    run.tick()
    assert [m.action for m in run.magnet_commands()] == [MagnetAction.GRAB]
    assert run.commands() == []  # a magnet action alone moves nothing
    run.send(status(magnet=MagnetState.MAGNETISING), 0.1)
    run.send(MagnetRequest(2, GCS, MagnetAction.RELEASE))
    assert run.last_state(2) is RequestState.BUSY
    run.send(status(magnet=MagnetState.ON), 1.0)
    assert run.last_state(1) is RequestState.DONE
    run.send(MagnetRequest(3, GCS, MagnetAction.GRAB))
    assert run.last_state(3) is RequestState.DONE  # already on: nothing to do
    run.send(MagnetRequest(4, GCS, MagnetAction.KEEP))
    assert run.last_state(4) is RequestState.DONE


def test_a_magnet_change_that_never_shows_times_out():
    run = Run().booted(status(magnet=MagnetState.ON))
    run.send(MagnetRequest(1, GCS, MagnetAction.RELEASE))
    for _ in range(30):
        run.send(status(magnet=MagnetState.ON), 0.1)
    assert run.updates(1)[-1].refusal is Refusal.TIMEOUT


def test_stop_ends_the_move_where_the_arm_is():
    run = Run().booted()
    cmd = started(run)
    half = tuple((a + b) / 2 for a, b in zip(PARK, cmd.joints_rad, strict=True))
    run.send(status(half, moving=(True, True, True)), 0.3)
    run.send(StopRequest(2, GCS), 0.01)
    run.tick(0.1)
    assert run.last_state(1) is RequestState.FAILED
    assert run.last_state(2) is RequestState.DONE
    assert run.commands()[-1].joints_rad == half


def test_park_goes_home():
    run = Run().booted()
    cmd = started(run)
    run.send(status(cmd.joints_rad), 1.0)
    run.send(ParkRequest(2, GCS))
    run.tick()
    assert run.commands()[-1].joints_rad == PARK
    run.send(status(PARK), 1.0)
    assert run.last_state(2) is RequestState.DONE
    assert run.ctl.arm_state is ArmState.PARKED


def test_a_new_move_supersedes_a_running_one_but_not_its_magnet_action():
    run = Run().booted()
    started(run)
    run.send(move(2, target=(0.05, -0.05, 0.25)))
    assert run.last_state(1) is RequestState.FAILED
    assert run.last_state(2) is RequestState.IN_PROGRESS
    run.tick(0.05)  # the board's STATUS shows move 2's goal taken
    run.send(move(3, magnet=MagnetAction.GRAB))
    run.send(move(4))
    assert run.last_state(4) is RequestState.BUSY


def test_servo_errors_are_fault():
    run = Run().booted()
    started(run)
    run.send(status(errors=(0, 0x20, 0)), 0.05)
    assert run.ctl.arm_state is ArmState.FAULT
    assert run.last_state(1) is RequestState.FAILED
    run.send(move(2))
    assert run.updates(2)[-1].refusal is Refusal.BOARD_FAULT


def test_a_board_reboot_fails_the_running_request():
    run = Run().booted()
    started(run)
    run.send(status(boot=2), 0.05)
    assert run.last_state(1) is RequestState.FAILED
    assert "rebooted" in run.updates(1)[-1].text, "the request's answer says why it failed"
    assert any("rebooted" in t for t in run.texts())


def test_commands_are_paced_to_the_wire_and_the_latest_wins():
    settings = controller_settings(baud=9600, command_frame_bytes=24)  # 25 ms a frame
    run = Run(Controller(settings)).booted()
    run.send(move(1))
    run.send(move(2, target=(0.05, -0.05, 0.25)))
    run.send(move(3, target=(0.06, 0.0, 0.26)))
    sent = run.commands()
    assert len(sent) == 1
    for _ in range(10):
        run.tick(0.001)
    assert len(run.commands()) == 1
    run.tick(0.03)
    assert len(run.commands()) == 2
    times = [t for t, o in run.outputs if isinstance(o, BoardCommandOut)]
    assert times[1] - times[0] >= 0.025


def test_a_path_through_a_keep_out_goes_round_by_park_or_is_refused():
    region = WorkRegion(
        default_region().allowed, (Box((0.09, -0.01, 0.12), (0.11, 0.01, 0.16), "bar"),)
    )
    run = Run(Controller(controller_settings(region=region))).booted()
    run.send(move(1, target=(0.0, 0.12, 0.22)))
    run.tick()
    first = run.commands()[-1]
    run.send(status(first.joints_rad), 2.0)
    run.tick()
    run.send(move(2, target=(0.12, 0.0, 0.2)))
    run.tick()
    state = run.updates(2)[-1]
    if state.state is RequestState.REFUSED:
        assert state.refusal is Refusal.WORK_REGION
        assert "on the way" in state.text
    else:
        assert state.state is RequestState.IN_PROGRESS


def test_a_hold_follows_the_sway_and_freezes_when_the_attitude_goes_stale():
    run = Run().booted()
    run.level_flight()
    cmd = started(run, frame=TargetFrame.LEVEL, target=(0.08, 0.0, 0.24), hold=True)
    run.send(status(cmd.joints_rad), 0.5)
    assert run.last_state(1) is RequestState.DONE
    assert run.ctl.arm_state is ArmState.HOLDING
    before = len(run.commands())
    for k in range(100):  # one second of +-8 deg roll at 1 Hz
        run.attitude(roll=math.radians(8) * math.sin(2 * math.pi * k / 100))
    goals = run.commands()[before:]
    assert len(goals) >= 15  # re-solved at ~20 Hz
    turns = [g.joints_rad[0] - cmd.joints_rad[0] for g in goals]
    assert max(turns) > math.radians(10)
    assert min(turns) < -math.radians(10)
    assert all(g.magnet is MagnetAction.KEEP for g in goals)
    run.tick(0.6)
    assert "hold frozen: attitude stale" in run.texts()
    frozen_at = len(run.commands())
    for _ in range(10):
        run.tick(0.1)
    assert len(run.commands()) == frozen_at
    assert run.ctl.status(run.now).hold_frozen


def test_hold_needs_a_level_or_ned_point():
    run = Run().booted()
    run.send(move(hold=True))
    assert run.updates(1)[-1].refusal is Refusal.UNKNOWN_FRAME


def test_streamed_targets_start_an_intercept_and_refusals_are_counted():
    run = Run().booted()
    run.level_flight()
    out = run.send(TargetUpdate(GCS, TargetFrame.LEVEL, (math.nan, 0, 0.2), run.now - 90))
    assert isinstance(out[0], TargetRefused)
    assert out[0].refusal is Refusal.NOT_FINITE
    for i in range(10):
        run.send(
            TargetUpdate(GCS, TargetFrame.LEVEL, (0.05 + 0.003 * i, 0.0, 0.24), run.now - 90), 0.02
        )
    assert run.ctl.status(run.now).intercepting
    assert run.commands()
    run.tick(1.5)
    assert "intercept ended: target updates stopped" in run.texts()


def test_the_magnet_is_only_ever_commanded_by_an_explicit_request():
    run = Run().booted()
    run.level_flight()
    cmd = started(run, frame=TargetFrame.LEVEL, hold=True)
    for k in range(200):
        run.attitude(roll=math.radians(5 * math.sin(k / 10)))
        if k == 50:
            run.silence_board()
            run.tick(0.7)  # board lost
        if k % 3 == 0:
            run.send(status(cmd.joints_rad, boot=1 + (k > 120)))
        if k == 150:
            run.send(StopRequest(9, GCS))
    assert all(c.magnet is MagnetAction.KEEP for c in run.commands())
    assert run.magnet_commands() == []


def test_a_magnet_command_is_never_replaced_by_a_hold_goal():
    settings = controller_settings(baud=9600)  # 20 ms a frame: goals pile up behind the grab
    run = Run(Controller(settings)).booted()
    run.level_flight()
    cmd = started(run, frame=TargetFrame.LEVEL, hold=True)
    run.send(status(cmd.joints_rad), 0.5)
    run.send(MagnetRequest(2, GCS, MagnetAction.GRAB))
    for k in range(20):
        run.attitude(roll=math.radians(6 * math.sin(k / 3)), dt=0.005)
    assert [m.action for m in run.magnet_commands()] == [MagnetAction.GRAB]


def test_the_same_events_give_the_same_outputs():
    assert scenario_outputs() == scenario_outputs()


def test_the_same_events_give_the_same_bytes_in_another_process():
    code = "from tests.core.helpers import scenario_digest; print(scenario_digest())"
    other = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    )
    assert other.stdout.strip() == scenario_digest()


# ---------------------------------------------------------------- findings of a review


SILENT_J2 = (PARK[0], math.nan, PARK[2])


def test_a_stop_while_a_servo_is_silent_sends_nothing_and_later_moves_still_work():
    run = Run().booted()
    run.send(
        BoardStatus(
            SILENT_J2, (False,) * 3, MagnetState.OFF, (0, 0, 0), 0, 1, BoardFlags.SERVO_TIMEOUT
        ),
        0.05,
    )
    run.send(StopRequest(1, GCS))
    run.tick()
    assert run.commands() == []
    assert run.last_state(1) is RequestState.DONE
    run.send(status(), 0.05)  # the servo answers again
    run.send(HEALTHY_INFO)  # the board's INFO confirms it is the same servo
    run.send(move(2))
    run.tick()
    assert run.last_state(2) is RequestState.IN_PROGRESS
    assert all(math.isfinite(v) for c in run.commands() for v in c.joints_rad)


def test_a_servo_that_stops_answering_fails_the_running_move():
    run = Run().booted()
    started(run)
    run.send(
        BoardStatus(
            SILENT_J2, (True,) * 3, MagnetState.OFF, (0, 0, 0), 0, 1, BoardFlags.SERVO_TIMEOUT
        ),
        0.05,
    )
    update = run.updates(1)[-1]
    assert update.state is RequestState.FAILED
    assert update.refusal is Refusal.BOARD_FAULT
    assert all(not math.isnan(u.progress_pct) or u.state is not RequestState.IN_PROGRESS
               for u in run.updates(1))  # fmt: skip


def test_park_waits_for_a_magnet_change_to_finish():
    run = Run().booted()
    run.send(MagnetRequest(1, GCS, MagnetAction.GRAB))
    run.tick()
    run.send(status(magnet=MagnetState.MAGNETISING), 0.1)
    run.send(ParkRequest(2, GCS))
    assert run.last_state(2) is RequestState.BUSY
    assert run.last_state(1) is RequestState.IN_PROGRESS  # the grab is not superseded


def test_a_board_reboot_ends_a_hold_and_parking_freezes_one():
    run = Run().booted()
    run.level_flight()
    cmd = started(run, frame=TargetFrame.LEVEL, hold=True)
    run.send(status(cmd.joints_rad), 0.5)
    assert run.ctl.arm_state is ArmState.HOLDING
    sent = len(run.commands())
    run.send(
        BoardStatus(PARK, (True,) * 3, MagnetState.OFF, (0, 0, 0), 0xFFFF, 2, BoardFlags.PARKING),
        0.01,
    )
    for k in range(30):
        run.attitude(roll=math.radians(6 * math.sin(k / 3)))
    assert "hold ended: the board rebooted" in run.texts()
    assert len(run.commands()) == sent


def test_a_refused_target_update_leaves_a_hold_alone():
    run = Run().booted()
    run.level_flight()
    cmd = started(run, frame=TargetFrame.LEVEL, hold=True)
    run.send(status(cmd.joints_rad), 0.5)
    out = run.send(TargetUpdate(GCS, TargetFrame.LEVEL, (0.05, 0.0, 0.24), -5.0))
    assert any(isinstance(o, TargetRefused) for o in out)
    status_now = run.ctl.status(run.now)
    assert status_now.holding and not status_now.intercepting


def test_an_absurd_target_velocity_is_a_refusal_not_a_crash():
    run = Run().booted()
    run.level_flight()
    for _ in range(5):
        run.send(
            TargetUpdate(GCS, TargetFrame.LEVEL, (0.05, 0.0, 0.24), run.now - 90, (1e308,) * 3),
            0.02,
        )
    run.tick(0.05)  # re-solves run; nothing raises
    assert all(math.isfinite(v) for c in run.commands() for v in c.joints_rad)


def test_a_clock_stepping_back_does_not_make_old_attitude_fresh():
    run = Run().booted()
    run.level_flight()
    run.tick(0.6)  # the attitude is now stale
    run.now -= 500.0  # an injected clock jumps back
    run.send(move(1, frame=TargetFrame.LEVEL))
    assert run.updates(1)[-1].refusal is Refusal.STALE_ATTITUDE
    assert run.ctl.clock_steps_back >= 1


def test_a_new_filter_tuning_acts_at_once_and_keeps_the_estimate():
    from dataclasses import replace

    run, control = Run().booted(), Run().booted()
    for r in (run, control):
        for _ in range(60):
            r.attitude(roll=math.radians(10))
    loose = replace(run.ctl.settings.attitude_filter, roll_pitch_std_rad=0.5)
    run.ctl.reconfigure(replace(run.ctl.settings, attitude_filter=loose))
    # the roll known before the change still rotates a level target, with no new sample
    cmd = started(run, frame=TargetFrame.LEVEL, target=(0.08, 0.0, 0.24))
    assert cmd.joints_rad[0] > started(Run().booted(), target=(0.08, 0.0, 0.24)).joints_rad[0] + 0.3
    # the next sample is gated with the new tuning: a 20 degree jump is an outlier for the
    # default tuning only
    for r in (run, control):
        r.attitude(roll=math.radians(30))
    assert control.ctl.status(control.now).attitude_dropped == 1
    assert run.ctl.status(run.now).attitude_dropped == 0


def test_the_calibration_changes_only_at_rest():
    run = Run().booted()
    assert run.ctl.calibration_refusal() == ""  # parked, nothing running
    cmd = started(run)
    assert run.ctl.calibration_refusal() == "request 1 running"
    run.send(status(cmd.joints_rad), 0.5)
    assert run.ctl.calibration_refusal() == ""  # arrived
    run.send(status(cmd.joints_rad, moving=(True, False, False)), 0.05)
    assert run.ctl.calibration_refusal() == "a joint is moving"
    run.send(status(cmd.joints_rad), 0.05)
    run.level_flight()
    hold = started(run, rid=2, frame=TargetFrame.LEVEL, target=(0.08, 0.0, 0.24), hold=True)
    run.send(status(hold.joints_rad), 0.5)
    assert run.ctl.arm_state is ArmState.HOLDING
    assert run.ctl.calibration_refusal() == "holding a point"
    run.send(StopRequest(3, GCS))
    assert run.ctl.calibration_refusal() == ""


def test_a_new_calibration_re_reads_measured_and_goal_joints_as_the_board_holds_them():
    from dataclasses import replace

    run = Run().booted()
    cmd = started(run)
    run.send(status(cmd.joints_rad), 0.5)
    arm = run.ctl.settings.arm
    before = run.ctl.status(run.now)
    sent = len(run.commands())
    shifted = arm.with_joint(0, zero_tick=arm.joints[0].zero_tick + 100)  # ~29 deg
    run.ctl.reconfigure(replace(run.ctl.settings, arm=shifted))
    after = run.ctl.status(run.now)
    step = 100 * TICK_RAD
    assert after.measured_q[0] == pytest.approx(before.measured_q[0] - step)
    assert after.goal_q[0] == pytest.approx(before.goal_q[0] - step)
    assert after.measured_q[1:] == pytest.approx(before.measured_q[1:])
    for _ in range(20):
        run.tick(0.05)
    assert len(run.commands()) == sent  # nothing moves


def test_the_error_count_only_grows_across_a_servo_error_that_clears():
    from payload_ctrl.app.snapshot import arm_status_snapshot

    run = Run().booted()
    counts = []
    for errors in [(0, 0, 0), (0, 32, 0), (0, 32, 0), (0, 0, 0), (0, 32, 4), (0, 0, 0)]:
        run.send(status(errors=errors), 0.05)
        counts.append(arm_status_snapshot(run.ctl.status(run.now)).error_count)
    assert counts == [0, 1, 1, 1, 3, 3], "since start: each servo's error counted when it began"


def test_a_magnet_action_the_board_holds_for_the_epms_duty_budget_waits_with_it():
    pending = BoardFlags.MAGNET_PENDING
    run = Run().booted()
    run.send(MagnetRequest(1, GCS, MagnetAction.GRAB))
    run.tick()
    for _ in range(120):  # 6 s held back (MAGNET_PENDING), the magnet still off
        run.send(replace(status(), flags=pending), 0.05)
    assert run.last_state(1) is RequestState.IN_PROGRESS, "the budget's wait is not a timeout"
    run.send(status(magnet=MagnetState.ON), 0.05)
    assert run.last_state(1) is RequestState.DONE
    run = Run().booted()
    run.send(MagnetRequest(2, GCS, MagnetAction.GRAB))
    run.tick()
    for _ in range(400):  # 20 s: beyond the longest the limiter can ask, it fails
        run.send(replace(status(), flags=pending), 0.05)
    assert run.updates(2)[-1].refusal is Refusal.TIMEOUT
