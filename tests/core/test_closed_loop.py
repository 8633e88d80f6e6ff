"""The core with the emulated board and a swaying vehicle, in simulated time."""

from sitl_scripts.scenarios import hold_in_sway, meet_drifting_target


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
