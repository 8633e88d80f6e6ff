"""The configuration's defaults give the core the defaults it documents."""

import math

import pytest

from payload_ctrl.app.wiring import COMMAND_FRAME_BYTES, controller_settings
from payload_ctrl.config import default_config, load_config_text
from payload_ctrl.core.settings import ControllerSettings
from payload_ctrl.estimation.attitude import AttitudeFilterConfig


def test_default_config_gives_the_core_its_own_defaults():
    got = controller_settings(default_config())
    ref = ControllerSettings()
    assert got.arm == ref.arm
    assert got.region == ref.region
    assert got.attitude_stale_s == ref.attitude_stale_s
    assert got.tilt_limit_rad == pytest.approx(ref.tilt_limit_rad)
    assert got.hold_rate_hz == ref.hold_rate_hz
    assert got.board_timeout_s == ref.board_timeout_s
    assert got.baud == ref.baud


def test_filter_tuning_in_degrees_is_the_filters_own_to_half_a_percent():
    got = controller_settings(default_config()).attitude_filter
    ref = AttitudeFilterConfig()
    for name in ("roll_pitch_accel_std_rad_s2", "roll_pitch_std_rad", "rate_std_rad_s"):
        assert getattr(got, name) == pytest.approx(getattr(ref, name), rel=5e-3)
    assert got.gate_probability == pytest.approx(ref.gate_probability, abs=2e-6)


def test_an_arm_command_frame_is_19_bytes():
    # 'b', size, id, 15 payload bytes, checksum (docs/board-protocol.md)
    assert COMMAND_FRAME_BYTES == 19


def test_a_file_value_reaches_the_core():
    cfg = load_config_text("[control]\ntilt_limit_deg = 20.0\n")
    assert controller_settings(cfg).tilt_limit_rad == pytest.approx(math.radians(20))
