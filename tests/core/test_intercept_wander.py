"""An intercept of a still object in LOCAL_NED while the vehicle's position estimate wanders (a
GNSS estimate's error drifts at centimetres a second; its velocity follows the vehicle): the
vision fixes, made with that estimate, carry the wander, and the arm must still aim at where
the object truly is from the vehicle (``core.odometry``)."""

from __future__ import annotations

import math
import random

import pytest

from payload_ctrl.core.events import TargetFrame, TargetUpdate, VehiclePosition
from payload_ctrl.core.odometry import EstimateOffset
from payload_ctrl.core.targets import ned_target_to_arm
from payload_ctrl.kinematics import default_arm, forward
from tests.core.helpers import GCS, Run, status
from tests.settings import controller_settings

OBJECT = (0.10, 0.05, 0.0)
"""The still object (LOCAL_NED, m)."""
VEHICLE = (0.0, 0.0, -0.24)
"""The hovering vehicle, truly (LOCAL_NED, m)."""
WANDER_M_S = (0.04, -0.03, 0.0)
"""How fast the estimate's error drifts (m/s): a GNSS estimate's, a few centimetres a second."""
GAP_S = controller_settings().position_stale_s
"""The longest interval (s) the twin is carried over: as long as a position stays fresh."""


def test_the_arm_aims_at_the_object_from_the_vehicle_whatever_the_estimate_wanders():
    settings = controller_settings()
    arm = default_arm()
    run = Run().booted()
    run.level_flight()
    start = run.now
    rng = random.Random(5)

    def wander(t: float) -> tuple[float, float, float]:
        # it drifts one way, then back: the track cannot take it for a constant velocity
        k = math.sin(2.0 * math.pi * (t - start) / 4.0) * 4.0 / (2.0 * math.pi)
        return (WANDER_M_S[0] * k, WANDER_M_S[1] * k, 0.0)

    def estimate(t: float) -> tuple[float, float, float]:
        w = wander(t)
        return (VEHICLE[0] + w[0], VEHICLE[1] + w[1], VEHICLE[2] + w[2])

    errors: list[float] = []
    true_arm = ned_target_to_arm(OBJECT, VEHICLE, 0, 0, 0, settings.mount)
    for i in range(600):  # 6 s at 100 Hz
        if i % 3 == 0:  # LOCAL_POSITION_NED at 33 Hz: the estimate; the velocity: the vehicle's
            run.send(VehiclePosition(run.now - 90.0, estimate(run.now), (0.0, 0.0, 0.0)))
        if i % 5 == 0:  # vision at 20 Hz, made with the estimate
            e = estimate(run.now)
            fix = tuple(e[a] + OBJECT[a] - VEHICLE[a] + rng.gauss(0.0, 0.002) for a in range(3))
            run.send(TargetUpdate(GCS, TargetFrame.LOCAL_NED, fix, run.now - 90.0))  # type: ignore[arg-type]
            if run.commands():
                run.send(status(run.commands()[-1].joints_rad))
        run.attitude()
        if i >= 300 and i % 5 == 0 and run.commands():  # after 3 s: where the goals put it
            errors.append(
                math.dist(forward(arm, run.commands()[-1].joints_rad).end_effector, true_arm)
            )
    assert errors, "the intercept sent goals"
    worst = max(errors)
    # the fixes as they came, tracked: 18 mm off as the wander turns; taken out: within 4 mm
    assert worst < 0.004, f"a goal {worst * 1e3:.1f} mm from the object"


def test_the_offset_is_the_estimate_less_its_velocity_carried_twin():
    offset = EstimateOffset()
    for k in range(11):  # 1 s at 10 Hz, flying 1 m/s north; the estimate drifts 5 cm east
        t = 0.1 * k
        offset.on_position(VehiclePosition(t, (1.0 * t, 0.05 * t, -2.0), (1.0, 0.0, 0.0)), GAP_S)
    assert offset.latest() == pytest.approx((0.0, 0.05, 0.0))
    assert offset.at(0.55) == pytest.approx((0.0, 0.0275, 0.0))  # between two reports
    offset.on_position(VehiclePosition(3.0, (9.0, 9.0, 9.0), (1.0, 0.0, 0.0)), GAP_S)  # after a gap
    assert offset.latest() == pytest.approx((0.0, 0.05, 0.0)), "a gap says nothing of the wander"
    offset.on_position(VehiclePosition(3.1, (9.1, 9.0, 9.0), (math.nan, 0.0, 0.0)), GAP_S)
    assert offset.latest() == pytest.approx((0.0, 0.05, 0.0)), "nor a velocity not known"
