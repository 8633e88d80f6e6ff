"""The core with the emulated board and a swaying vehicle, in simulated time."""

import math

import pytest

from sitl_scripts.scenarios import (
    DRIFTS,
    READY_LEVEL_M,
    hold_in_sway,
    magnet_down_window,
    meet_drifting_target,
)
from tests.settings import controller_settings


def test_hold_is_at_least_five_times_steadier_than_the_thesis():
    thesis = hold_in_sway(compensate=False)
    held = hold_in_sway(compensate=True)
    print(f"RMS thesis {thesis.rms_m * 1000:.1f} mm, held {held.rms_m * 1000:.2f} mm")
    assert thesis.rms_m > 0.015  # +-10 deg of roll at 0.22 m really moves the magnet
    assert held.rms_m * 5 <= thesis.rms_m
    assert held.max_m < 0.01


def test_a_target_drifting_at_30_cm_s_is_met_within_2_cm():
    meet = meet_drifting_target()
    print(f"closest {meet.closest_m * 1000:.1f} mm at {meet.at_s:.2f} s")
    assert meet.closest_m <= 0.02


@pytest.mark.parametrize(("start", "velocity"), DRIFTS, ids=[str(v[:2]) for _, v in DRIFTS])
def test_from_the_ready_pose_a_target_drifting_any_way_is_met_within_2_cm(start, velocity):
    meet = meet_drifting_target(
        start_level_m=start, velocity_m_s=velocity, ready_level_m=READY_LEVEL_M
    )
    assert meet.closest_m <= 0.02


def test_from_park_a_target_met_only_beside_a_face_is_met_within_2_cm():
    """The (+0.2, +0.2) m/s drift is magnet-down in reach from park only 1.46-1.52 s in, beside
    the box's +x face; the straight way there bulges out of the box, and going only part of it
    each re-solve got the arm there 40 mm late: the way round it keeps joint 3 at its limit."""
    start, velocity = (-0.15, -0.20, 0.24), (0.2, 0.2, 0.0)
    assert (start, velocity) in DRIFTS
    park = controller_settings().arm.park_rad
    window = magnet_down_window(start, velocity, park, step_s=0.002)
    assert window.earliest_arrival_s < window.leaves_s < window.earliest_arrival_s + 0.1
    meet = meet_drifting_target(start_level_m=start, velocity_m_s=velocity)
    print(f"closest {meet.closest_m * 1000:.1f} mm at {meet.at_s:.2f} s")
    assert meet.closest_m <= 0.02


def test_from_park_the_diagonal_drift_cannot_be_met_with_the_magnet_down():
    """The arm's speed limits, not the controller: every magnet-down pose on the path takes longer
    to reach from the parking pose than the target stays where the arm can take it."""
    window = magnet_down_window(
        (0.30, -0.15, 0.24), (-0.2, 0.2, 0.0), controller_settings().arm.park_rad
    )
    assert window.enters_s < window.leaves_s < 2.0
    assert window.earliest_arrival_s == math.inf
