"""The steering's vertical track (``sitl_scripts.steering``): the object's own height in the
estimate frame, its acceleration fed forward low-passed; a heaving vehicle over a still object
is not taken for a heaving object."""

from __future__ import annotations

import math
import random

from sitl_scripts.steering import OuterLoop, Steering

GRAB_DOWN_M = 0.23


def _fly(
    object_m: float, object_hz: float, vehicle_m: float, vehicle_hz: float
) -> dict[str, float]:
    """20 s of fixes (20 Hz, 4 mm noise, seeded) and positions (30 Hz) with the object and the
    vehicle heaving ``object_m`` / ``vehicle_m`` (m amplitude) at their frequencies (Hz); the
    setpoints (50 Hz) after 8 s: rms of the acceleration fed forward down, of its error against
    the object's, of the object's, and the largest velocity down (m/s^2, m/s)."""
    rng = random.Random(5)
    steer = Steering((0.0, 0.0, GRAB_DOWN_M), loop=OuterLoop(0.0, 0.0, 0.0))
    w_obj, w_veh = 2.0 * math.pi * object_hz, 2.0 * math.pi * vehicle_hz
    fed, wrong, true, fastest = [], [], [], 0.0
    for k in range(2000):
        t = k * 0.01
        down = -2.0 + vehicle_m * math.sin(w_veh * t)
        if k % 3 == 0:
            steer.on_position(
                t, (0.0, 0.0, down), (0.0, 0.0, vehicle_m * w_veh * math.cos(w_veh * t))
            )
        if k % 5 == 0:
            seen = object_m * math.sin(w_obj * t) - down + rng.gauss(0.0, 0.004)
            steer.on_relative_fix(t, (0.0, 0.0, seen))
        target = steer.setpoint(t) if k % 2 == 0 else None
        if target is not None and t > 8.0:
            a = -object_m * w_obj**2 * math.sin(w_obj * t)
            fed.append(target[2][2])
            wrong.append(target[2][2] - a)
            true.append(a)
            fastest = max(fastest, abs(target[1][2]))

    def rms(values: list[float]) -> float:
        return math.sqrt(sum(v * v for v in values) / len(values))

    return {"fed": rms(fed), "wrong": rms(wrong), "true": rms(true), "fastest": fastest}


def test_a_still_object_under_a_heaving_vehicle_is_taken_for_still():
    got = _fly(0.0, 0.2, 0.3, 1.0)  # the vehicle 0.3 m up and down each second
    assert got["fed"] < 0.05, got
    assert got["fastest"] < 0.1, got


def test_a_sea_state_3_heave_is_followed_with_its_acceleration():
    """0.5 m at 0.2 Hz (Hs about 1 m): the acceleration fed forward is the heave's within a
    little over half of it (the low-pass's lag and the fixes' noise), its velocity the
    heave's."""
    got = _fly(0.5, 0.2, 0.0, 0.2)
    assert got["wrong"] < 0.7 * got["true"], got
    assert 0.55 < got["fastest"] < 0.8, got  # the heave's 0.63 m/s


def test_a_short_sea_is_mostly_left_to_the_arm():
    """0.1 m at 0.7 Hz (sea state 2): the low-pass takes its acceleration down to about 60 %
    (fed as it is, its noise and lag made the vehicle's heave worse than none)."""
    got = _fly(0.1, 0.7, 0.0, 0.2)
    assert got["fed"] < 0.7 * got["true"], got
