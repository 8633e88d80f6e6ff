"""Board frames <-> core events through the joint calibration."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from payload_ctrl.board.convert import (
    board_limits,
    command_frame,
    joint_tick,
    report_event,
    speed_units,
    status_event,
    tick_window,
    wire_seq,
)
from payload_ctrl.board.protocol import (
    MAX_SEQ,
    NO_POSITION,
    MagnetOp,
    MagnetReport,
    RefusalReason,
    StatusBits,
)
from payload_ctrl.board.reports import RefusalReport, ServoReport, StatusReport
from payload_ctrl.core.events import (
    BoardCommandOut,
    BoardFlags,
    BoardRefusal,
    MagnetAction,
    MagnetState,
)
from payload_ctrl.errors import InvalidInputError
from payload_ctrl.kinematics.arm import RPM_TO_RAD_S, TICK_RAD, default_arm

ARM = default_arm()
DEG = math.radians


def test_board_limits_follow_the_effective_limits_of_the_default_arm():
    # J1: the servo's whole range; J2 0..100 deg; J3 -100..100 deg (100 deg = 341 ticks exactly)
    assert board_limits(ARM) == ((0, 1023), (512, 853), (171, 853))


def test_thesis_speeds_in_servo_units():
    assert speed_units(10 * RPM_TO_RAD_S) == 90
    assert speed_units(15 * RPM_TO_RAD_S) == 135


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, 1023.6 * 0.111 * RPM_TO_RAD_S])
def test_unusable_speed_is_refused(bad):
    with pytest.raises(InvalidInputError):
        speed_units(bad)


def test_command_frame_uses_the_calibration():
    cmd = BoardCommandOut(
        seq=7,
        joints_rad=(DEG(0), DEG(100), DEG(-100)),
        speeds_rad_s=(10 * RPM_TO_RAD_S, 15 * RPM_TO_RAD_S, 15 * RPM_TO_RAD_S),
        magnet=MagnetAction.GRAB,
    )
    frame = command_frame(cmd, ARM)
    assert frame.goal_ticks == (512, 853, 171)
    assert frame.speed_units == (90, 135, 135)
    assert frame.magnet == MagnetOp.GRAB and frame.seq == 7
    mirrored = ARM.with_joint(0, zero_tick=500.0, sign=-1)
    assert command_frame(cmd, mirrored).goal_ticks[0] == 500
    cmd2 = BoardCommandOut(7, (DEG(30), DEG(50), 0.0), cmd.speeds_rad_s, MagnetAction.KEEP)
    assert command_frame(cmd2, mirrored).goal_ticks[0] == round(500 - DEG(30) / TICK_RAD)


def test_command_outside_the_limits_is_passed_for_the_board_to_refuse():
    cmd = BoardCommandOut(1, (0.0, DEG(-20), 0.0), (1.0, 1.0, 1.0), MagnetAction.KEEP)
    assert command_frame(cmd, ARM).goal_ticks[1] < board_limits(ARM)[1][0]


def test_command_beyond_the_servo_or_not_finite_raises():
    with pytest.raises(InvalidInputError):
        command_frame(BoardCommandOut(1, (DEG(170), 0, 0), (1, 1, 1), MagnetAction.KEEP), ARM)
    with pytest.raises(InvalidInputError):
        command_frame(BoardCommandOut(1, (math.nan, 0, 0), (1, 1, 1), MagnetAction.KEEP), ARM)


@given(
    st.floats(400.0, 620.0),
    st.sampled_from([1, -1]),
    st.floats(0.0, 1.0),
)
def test_an_angle_inside_the_limits_never_rounds_to_a_tick_the_board_refuses(zero, sign, frac):
    arm = ARM.with_joint(2, zero_tick=zero, sign=sign)
    lo, hi = arm.limits[2]
    angle = lo + frac * (hi - lo)
    tick = joint_tick(arm.joints[2], angle)
    t_lo, t_hi = tick_window(arm.joints[2])
    assert t_lo <= tick <= t_hi
    assert abs(arm.joints[2].tick_to_angle(tick) - angle) <= TICK_RAD  # at most a tick off
    # and every tick of the window is a legal joint angle
    for t in (t_lo, t_hi):
        assert lo - 1e-9 <= arm.joints[2].tick_to_angle(t) <= hi + 1e-9


@given(st.integers(0, 10**9))
def test_wire_seq_stays_in_range(seq):
    assert 0 <= wire_seq(seq) <= MAX_SEQ
    if seq <= MAX_SEQ:
        assert wire_seq(seq) == seq
    assert wire_seq(seq) == wire_seq(seq + MAX_SEQ + 1)


def test_status_event_in_joint_terms():
    report = StatusReport(
        last_seq=9,
        boot_count=2,
        flags=StatusBits.SERVO_TIMEOUT,
        magnet=MagnetReport.MAGNETISING,
        moving=(False, True, False),
        voltage_dv=118,
        rx_errors=0,
        servos=(
            ServoReport(512, 250, 0, 30),
            ServoReport(853, -1000, 0x20, 41),
            ServoReport(NO_POSITION, 0, 0, 0),
        ),
    )
    ev = status_event(report, ARM)
    assert ev.joints_rad[0] == 0.0
    assert ev.joints_rad[1] == pytest.approx(DEG(100))
    assert math.isnan(ev.joints_rad[2])
    assert ev.moving == (False, True, False)
    assert ev.magnet == MagnetState.MAGNETISING
    assert ev.servo_errors == (0, 0x20, 0)
    assert ev.load == (0.25, -1.0, 0.0)
    assert ev.temperature_c == (30.0, 41.0, 0.0)
    assert ev.voltage_v == pytest.approx(11.8)
    assert (ev.last_seq, ev.boot_count, ev.flags) == (9, 2, BoardFlags.SERVO_TIMEOUT)
    no_volts = StatusReport(9, 2, StatusBits.NONE, MagnetReport.UNKNOWN, (False,) * 3, 0, 0)
    assert math.isnan(status_event(no_volts, ARM).voltage_v)
    assert status_event(no_volts, ARM).magnet == MagnetState.UNKNOWN


@given(st.integers(0, 0xFF))
def test_every_status_wire_bit_reaches_the_core_under_its_own_name(bits):
    report = StatusReport(1, 1, StatusBits(bits), MagnetReport.OFF, (False,) * 3, 120, 0)
    flags = status_event(report, ARM).flags
    assert {f.name for f in flags} == {b.name for b in StatusBits(bits)}


def test_refusal_event_keeps_the_wire_reason_code():
    ev = report_event(RefusalReport(4, RefusalReason.OUTSIDE_LIMITS, 2), ARM)
    assert ev == BoardRefusal(seq=4, reason=4)


@given(st.integers(0, 1023), st.floats(300.0, 700.0), st.sampled_from([1, -1]))
def test_a_reported_tick_converts_back_to_the_same_tick(tick, zero, sign):
    arm = ARM.with_joint(0, zero_tick=zero, sign=sign)
    servos = (ServoReport(tick), ServoReport(600), ServoReport(512))
    report = StatusReport(0, 1, StatusBits.NONE, MagnetReport.ON, (False,) * 3, 120, 0, servos)
    angle = status_event(report, arm).joints_rad[0]
    assert arm.joints[0].angle_to_tick(angle) == tick
