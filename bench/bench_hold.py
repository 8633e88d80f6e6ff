"""Hold and intercept figures from the seeded closed loop (core + emulated board + sway).

The hold's envelope: the magnet's RMS (and worst) distance from a held level-frame point while
the vehicle rolls +-10, 15 and 20 deg at 0.5 and 1 Hz, against the peak roll rate, for the thesis
(solve once for level flight), for this controller, and for the physical bound: an ideal arm (on
whole ticks, no latency, the attitude exact) under the configured joint speed caps, each joint
turning toward where the sway demands it now (``sitl_scripts.scenarios.sway_bound``); also that
arm knowing the sway ahead, and at the AX-12A's own 59 rpm. Then the closest approach to targets
drifting at about 0.3 m/s in eight directions, from the parking pose and from the ready pose
(``READY_LEVEL_M``), with whether a magnet-down meeting is possible at all from the parking pose.
Goals: the hold within 1.5x of the bound in every case; every target met within 2 cm from the
ready pose, and from the parking pose where a magnet-down meeting is possible in time.
``--short``: one sway case, three seconds, and one drift (the suite's run).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, run by path

from payload_ctrl.kinematics.arm import RPM_TO_RAD_S
from payload_ctrl.tools.args import Parser
from sitl_scripts.scenarios import (
    DRIFTS,
    READY_LEVEL_M,
    SWAY_CASES,
    hold_in_sway,
    magnet_down_window,
    meet_drifting_target,
    sway_bound,
)
from tests.settings import controller_settings

NO_LOAD_RAD_S = 59.0 * RPM_TO_RAD_S
"""The AX-12A's no-load speed (e-Manual: 59 rpm at 12 V), the servo's own cap."""


def envelope(cases: tuple[tuple[float, float], ...], seconds: float) -> float:
    """Print the hold's envelope; returns the worst ratio of this controller to the bound."""
    arm = controller_settings().arm
    caps = arm.max_speeds_rad_s
    rpm = "/".join(f"{v / RPM_TO_RAD_S:.0f}" for v in caps)
    print(
        f"hold envelope, RMS (max) mm; caps {rpm} rpm; bound: an ideal arm at the caps that"
        " sees the sway now / knowing it ahead / at 59 rpm"
    )
    worst = 0.0
    for amp, hz in cases:
        bound = sway_bound(amp, hz, caps)
        free = sway_bound(amp, hz, (NO_LOAD_RAD_S,) * 3, ahead=False)
        thesis = hold_in_sway(compensate=False, roll_amp_deg=amp, roll_hz=hz, seconds=seconds)
        held = hold_in_sway(compensate=True, roll_amp_deg=amp, roll_hz=hz, seconds=seconds)
        ratio = held.rms_m / bound.chase_rms_m
        worst = max(worst, ratio)
        demanded = ", ".join(f"{v:.2f}" for v in bound.peak_joint_speed_rad_s)
        print(
            f"  +-{amp:2.0f} deg {hz:.1f} Hz, roll rate {bound.peak_roll_rate_deg_s:3.0f} deg/s"
            f" (joints {demanded} rad/s): bound {bound.chase_rms_m * 1e3:5.2f}"
            f" ({bound.chase_max_m * 1e3:4.1f}) / {bound.ahead_rms_m * 1e3:5.2f}"
            f" / {free.chase_rms_m * 1e3:4.2f}, thesis {thesis.rms_m * 1e3:5.1f}"
            f" ({thesis.max_m * 1e3:4.1f}), held {held.rms_m * 1e3:5.2f}"
            f" ({held.max_m * 1e3:4.1f}): {ratio:4.2f}x the bound (goal <= 1.5),"
            f" {thesis.rms_m / held.rms_m:4.1f}x smaller than the thesis"
        )
    print(f"  worst: {worst:.2f}x the bound")
    return worst


def intercepts(
    drifts: tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...],
) -> None:
    park = controller_settings().arm.park_rad
    print(f"intercepts (goal <= 20 mm); ready pose {READY_LEVEL_M} m, magnet down:")
    worst_ready = 0.0
    for start, velocity in drifts:
        window = magnet_down_window(start, velocity, park)
        from_park = meet_drifting_target(start_level_m=start, velocity_m_s=velocity)
        from_ready = meet_drifting_target(
            start_level_m=start, velocity_m_s=velocity, ready_level_m=READY_LEVEL_M
        )
        worst_ready = max(worst_ready, from_ready.closest_m)
        possible = (
            f"from {window.earliest_arrival_s:.2f} s"
            if window.earliest_arrival_s != math.inf
            else "never"
        )
        v = ", ".join(f"{x:+.1f}" for x in velocity[:2])
        verdict = ""
        if window.earliest_arrival_s != math.inf:  # the bound says it can be met: goal 20 mm
            verdict = " met" if from_park.closest_m <= 0.02 else " MISSED (goal <= 20)"
        print(
            f"  target at ({v}) m/s: from park {from_park.closest_m * 1e3:5.1f} mm{verdict}"
            f" (in reach {window.enters_s:.2f}-{window.leaves_s:.2f} s, magnet down possible"
            f" {possible}); from ready {from_ready.closest_m * 1e3:4.1f} mm"
        )
    print(f"  worst from the ready pose: {worst_ready * 1e3:.1f} mm")


def main() -> None:
    parser = Parser(description=__doc__)
    parser.add_argument("--short", action="store_true", help="one case of each, briefly")
    args = parser.parse_args()
    if args.short:
        envelope(SWAY_CASES[:1], seconds=3.0)
        intercepts(DRIFTS[:1])
    else:
        envelope(SWAY_CASES, seconds=10.0)
        intercepts(DRIFTS)


if __name__ == "__main__":
    main()
