"""Hold and intercept figures from the seeded closed loop (core + emulated board + sway).

Prints the magnet's RMS and worst distance from a held level-frame point with +-10 deg roll at
0.5 Hz, for the thesis (solve once for level flight) and for the hold; and the closest approach to
targets drifting at about 0.3 m/s in eight directions, from the parking pose and from the ready
pose (``READY_LEVEL_M``: straight ahead, magnet down, where the arm waits for an expected target).
For the parking pose it also prints whether a magnet-down meeting is possible at all: when the
target is inside what the arm takes, and the earliest the arm, at its speed limits, can be there
with the magnet down. Goals: hold RMS at least 5x smaller; every target met within 2 cm.
"""

from __future__ import annotations

from sitl_scripts.scenarios import (
    DRIFTS,
    READY_LEVEL_M,
    hold_in_sway,
    magnet_down_window,
    meet_drifting_target,
)
from tests.settings import controller_settings


def main() -> None:
    thesis = hold_in_sway(compensate=False)
    held = hold_in_sway(compensate=True)
    print(
        f"hold, +-10 deg roll at 0.5 Hz: thesis RMS {thesis.rms_m * 1e3:5.1f} mm"
        f" (max {thesis.max_m * 1e3:4.1f}), held RMS {held.rms_m * 1e3:5.2f} mm"
        f" (max {held.max_m * 1e3:4.1f}), {thesis.rms_m / held.rms_m:4.1f}x smaller (goal >= 5)"
    )
    park = controller_settings().arm.park_rad
    print(f"intercepts (goal <= 20 mm); ready pose {READY_LEVEL_M} m, magnet down:")
    worst_ready = 0.0
    for start, velocity in DRIFTS:
        window = magnet_down_window(start, velocity, park)
        from_park = meet_drifting_target(start_level_m=start, velocity_m_s=velocity)
        from_ready = meet_drifting_target(
            start_level_m=start, velocity_m_s=velocity, ready_level_m=READY_LEVEL_M
        )
        worst_ready = max(worst_ready, from_ready.closest_m)
        possible = (
            f"from {window.earliest_arrival_s:.2f} s"
            if window.earliest_arrival_s != float("inf")
            else "never"
        )
        v = ", ".join(f"{x:+.1f}" for x in velocity[:2])
        print(
            f"  target at ({v}) m/s: from park {from_park.closest_m * 1e3:5.1f} mm"
            f" (in reach {window.enters_s:.2f}-{window.leaves_s:.2f} s, magnet down possible"
            f" {possible}); from ready {from_ready.closest_m * 1e3:4.1f} mm"
        )
    print(f"  worst from the ready pose: {worst_ready * 1e3:.1f} mm")


if __name__ == "__main__":
    main()
