"""The autopilots' attitude shaping: AP_Math sqrt_controller, and the limits each keeps."""

from __future__ import annotations

import itertools
import math

from hypothesis import given
from hypothesis import strategies as st

from sitl_scripts.attitude_shaping import (
    ARDUPILOT_ACCEL_RP_MAX_RAD_S2,
    ARDUPILOT_SHAPING,
    PX4_RATE_MAX_RAD_S,
    PX4_SHAPING,
    AttitudeAxis,
    sqrt_controller,
)

errors = st.floats(-3.0, 3.0, allow_nan=False)
gains = st.floats(0.1, 20.0)
limits = st.floats(0.1, 100.0)
steps = st.sampled_from([0.0025, 0.002, 0.005, 0.01])


def test_the_atc_defaults_are_arducopters():
    assert math.degrees(ARDUPILOT_ACCEL_RP_MAX_RAD_S2) * 100 == 110000.0
    assert ARDUPILOT_SHAPING.input_tc_s == 0.15 and ARDUPILOT_SHAPING.angle_p == 4.5
    assert PX4_SHAPING.angle_p == 6.5 and math.degrees(PX4_RATE_MAX_RAD_S) == 220.0


@given(errors, gains, limits, steps)
def test_sqrt_controller_is_odd_linear_near_zero_and_never_overshoots_in_a_step(e, p, lim, dt):
    out = sqrt_controller(e, p, lim, dt)
    assert sqrt_controller(-e, p, lim, dt) == -out
    assert abs(out) <= abs(e) / dt + 1e-12
    assert out * e >= 0.0
    if abs(e) <= lim / p**2:
        assert out == min(abs(e * p), abs(e) / dt) * math.copysign(1.0, e) or e == 0.0
    else:  # the rate it asks can be stopped within the limit over the error left
        assert out * out <= 2.0 * lim * abs(e) + 1e-9


@given(errors, errors, errors)
def test_sqrt_controller_is_monotone_in_the_error(a, b, c):
    x, y = sorted((a, b))
    assert sqrt_controller(x, 4.5, 19.2, 0.0) <= sqrt_controller(y, 4.5, 19.2, 0.0)


@given(st.lists(st.floats(-0.8, 0.8), min_size=1, max_size=40), steps)
def test_ardupilots_target_never_accelerates_beyond_atc_accel_max(demands, dt):
    axis = AttitudeAxis(ARDUPILOT_SHAPING)
    for demand in demands:
        for _ in range(20):
            before = axis.target_rate_rad_s
            axis.step(demand, dt)
            change = abs(axis.target_rate_rad_s - before) / dt
            assert change <= ARDUPILOT_ACCEL_RP_MAX_RAD_S2 * (1 + 1e-9)


@given(st.lists(st.floats(-0.8, 0.8), min_size=1, max_size=40), steps, st.booleans())
def test_the_airframe_never_turns_faster_than_its_motors_or_px4s_rate_limit(demands, dt, px4):
    params = PX4_SHAPING if px4 else ARDUPILOT_SHAPING
    axis = AttitudeAxis(params)
    for demand in demands:
        for _ in range(20):
            before = axis.rate_rad_s
            accel = axis.step(demand, dt)
            assert abs(accel) <= params.max_accel_rad_s2 + 1e-9
            assert abs(axis.rate_rad_s - before) <= params.max_accel_rad_s2 * dt + 1e-9
            if px4:
                assert abs(axis.rate_rad_s) <= PX4_RATE_MAX_RAD_S + 1e-9


def test_a_step_in_the_lean_settles_without_a_jump_in_rate():
    axis = AttitudeAxis(ARDUPILOT_SHAPING)
    rates = []
    for _ in range(400):  # 2 s at 200 Hz toward 20 deg
        axis.step(math.radians(20.0), 0.005)
        rates.append(axis.rate_rad_s)
    assert abs(axis.angle_rad - math.radians(20.0)) < math.radians(0.2)
    assert (
        max(abs(b - a) for a, b in itertools.pairwise(rates)) / 0.005
        <= ARDUPILOT_ACCEL_RP_MAX_RAD_S2 * 1.2
    )
