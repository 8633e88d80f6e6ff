"""The hold against its physical bound (sitl_scripts.scenarios.sway_bound): an ideal arm under
the configured joint speed caps, and the bound's own arithmetic."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from payload_ctrl.kinematics import default_arm
from sitl_scripts.scenarios import capped_follow, chase, hold_in_sway, sway_bound

CAPS = default_arm().max_speeds_rad_s


def test_the_hold_in_a_10_degree_0_5_hz_roll_is_within_1_5x_of_an_ideal_arm_at_the_caps():
    bound = sway_bound(10.0, 0.5, CAPS, ahead=False)
    held = hold_in_sway(compensate=True, roll_amp_deg=10.0, roll_hz=0.5, seconds=6.0)
    assert bound.peak_joint_speed_rad_s[0] > CAPS[0], "joint 1 is at its cap at the peaks"
    assert held.rms_m <= 1.5 * bound.chase_rms_m, (held.rms_m, bound.chase_rms_m)


@settings(max_examples=40, deadline=None)
@given(
    st.floats(0.05, 1.0),
    st.floats(0.3, 3.0),
    st.floats(0.002, 0.05),
    st.floats(0.0, 2 * math.pi),
)
def test_the_ideal_arms_keep_their_caps_and_knowing_ahead_is_never_worse(amp, hz, cap, phase):
    t = np.arange(0.0, 2.0 / hz, 0.01)
    demand = amp * np.sin(2 * math.pi * hz * t + phase)
    chased = chase(np.column_stack([demand] * 3), np.array([cap] * 3))[:, 0]
    best = capped_follow(demand, cap)
    for way in (chased, best):
        assert np.all(np.abs(np.diff(way)) <= cap * (1 + 1e-9))
    grid = cap / 8  # the programme's resolution: it may lose up to a cell a step to the chase
    assert np.sum((best - demand) ** 2) <= np.sum((chased - demand) ** 2) + len(t) * grid**2 * 4
