"""The embedded defaults are the thesis's numbers (docs/kinematics.md); the builders give the
kinematics' objects."""

import math

import pytest

from payload_ctrl.config import Config, default_config
from payload_ctrl.kinematics import default_arm, default_region, forward
from payload_ctrl.kinematics.frames import IDENTITY

CFG = default_config()


def test_default_geometry_is_the_thesis_dh_table():
    arm = CFG.arm
    assert (arm.j1.a_m, arm.j1.d_m) == (0.023, 0.056)
    assert (arm.j2.a_m, arm.j2.d_m) == (0.150, 0.0)
    assert (arm.j3.a_m, arm.j3.d_m) == (0.100, 0.0)


def test_default_travel_and_speed_limits_are_the_thesis_ones():
    arm = CFG.arm
    assert [(j.min_deg, j.max_deg) for j in arm.joints] == [(-180, 180), (0, 100), (-100, 100)]
    assert [j.max_rpm for j in arm.joints] == [10, 15, 15]


def test_default_calibration_centres_each_servo_on_ids_1_to_3():
    assert [(j.servo_id, j.zero_tick, j.sign) for j in CFG.arm.joints] == [
        (1, 512, 1),
        (2, 512, 1),
        (3, 512, 1),
    ]


def test_default_work_region_is_the_310_by_320_mm_box():
    (box,) = CFG.region.allowed
    assert box.lo == (-0.155, -0.155, 0.0)
    assert box.hi == (0.155, 0.155, 0.320)
    assert CFG.region.keep_out == ()


def test_default_mount_is_no_offset_no_rotation():
    mount = CFG.to_mount()
    assert mount.offset_m == (0.0, 0.0, 0.0)
    for row, expected in zip(mount.rotation, IDENTITY, strict=True):
        assert row == pytest.approx(expected, abs=1e-15)


def test_default_rates_timeouts_and_identity():
    assert CFG.control.attitude_stale_s == 0.5
    assert CFG.control.hold_rate_hz == 20.0
    assert CFG.mavlink.status_hz == 10.0
    assert CFG.mavlink.heartbeat_hz == 1.0
    assert CFG.mavlink.sysid == 0  # latch the autopilot's
    assert CFG.mavlink.compid not in range(1, 7) and CFG.mavlink.compid != 195
    assert CFG.board.baud == 115200


def test_arm_model_built_from_the_defaults_is_default_arm():
    built, reference = CFG.to_arm_model(), default_arm()
    assert built.park_rad == pytest.approx(reference.park_rad, abs=1e-12)
    for got_lim, want_lim in zip(built.limits, reference.limits, strict=True):
        assert got_lim == pytest.approx(want_lim, abs=1e-12)
    for got, want in zip(built.joints, reference.joints, strict=True):
        assert got.alpha_rad == want.alpha_rad
        assert (got.a_m, got.d_m) == (want.a_m, want.d_m)
        assert (got.min_rad, got.max_rad) == pytest.approx((want.min_rad, want.max_rad), abs=1e-12)
        assert got.max_speed_rad_s == pytest.approx(want.max_speed_rad_s, rel=1e-12)
        assert (got.servo_id, got.zero_tick, got.sign) == (want.servo_id, want.zero_tick, want.sign)


def test_fk_check_value_through_the_built_model():
    ee = forward(CFG.to_arm_model(), (0.0, 0.0, 0.0)).end_effector
    assert tuple(v * 1000 for v in ee) == pytest.approx((273, 0, 56), abs=1e-9)


def test_work_region_built_from_the_defaults_is_default_region():
    assert CFG.to_work_region() == default_region()


def test_units_convert_to_si():
    j1 = CFG.arm.j1
    assert j1.max_rad == pytest.approx(math.pi)
    assert j1.max_speed_rad_s == pytest.approx(10 * 2 * math.pi / 60)
    assert CFG.arm.park_rad == pytest.approx((0.0, math.pi / 2, -math.pi / 2))
    assert CFG.control.tilt_limit_rad == pytest.approx(math.radians(CFG.control.tilt_limit_deg))


def test_default_config_is_config_with_no_arguments():
    assert default_config() == Config()
