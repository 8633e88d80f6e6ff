"""Hold and intercept figures from the seeded closed loop (core + emulated board + sway).

Prints the magnet's RMS and worst distance from a held level-frame point with +-10 deg roll at
0.5 Hz, for the thesis (solve once for level flight) and for the hold; and the closest approach to
a target drifting at 0.3 m/s. Goals: hold RMS at least 5x smaller; the target met within 2 cm.
"""

from __future__ import annotations

from sitl_scripts.scenarios import hold_in_sway, meet_drifting_target


def main() -> None:
    thesis = hold_in_sway(compensate=False)
    held = hold_in_sway(compensate=True)
    print(
        f"hold, +-10 deg roll at 0.5 Hz: thesis RMS {thesis.rms_m * 1e3:5.1f} mm"
        f" (max {thesis.max_m * 1e3:4.1f}), held RMS {held.rms_m * 1e3:5.2f} mm"
        f" (max {held.max_m * 1e3:4.1f}), {thesis.rms_m / held.rms_m:4.1f}x smaller (goal >= 5)"
    )
    for velocity in ((0.0, 0.3, 0.0), (-0.2, 0.2, 0.0)):
        start = (0.10, -0.30, 0.24) if velocity[0] == 0.0 else (0.30, -0.15, 0.24)
        meet = meet_drifting_target(start_level_m=start, velocity_m_s=velocity)
        print(
            f"intercept, target at {velocity} m/s: closest {meet.closest_m * 1e3:4.1f} mm"
            f" at {meet.at_s:.2f} s (goal <= 20 mm)"
        )


if __name__ == "__main__":
    main()
