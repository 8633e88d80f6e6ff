"""An intercept of an object drifting in LOCAL_NED with the vehicle flying along over it,
swaying fore and aft: each goal must be on the object. The meeting's scan moved the object along
its path but held the vehicle where it is when the goal acts: a goal ahead of the object by the
vehicle's travel over the meeting's lead (10.7 mm at 0.2 m/s; at 0.3 m/s the scan saw the
object run from the arm and found no meeting in time)."""

from __future__ import annotations

import math
import random

from payload_ctrl.core.events import TargetFrame, TargetUpdate, VehiclePosition
from payload_ctrl.core.targets import ned_target_to_arm
from payload_ctrl.kinematics import default_arm, forward
from tests.core.helpers import GCS, Run, status
from tests.settings import controller_settings

VELOCITY_M_S = (0.0, 0.2, 0.0)
"""The object's drift and the vehicle's mean flight (NED, m/s): 0.2 m/s, east."""
OBJECT_FROM_VEHICLE = (0.10, 0.05, 0.24)
"""Where the object is from the vehicle, on average (NED, m)."""
HEIGHT_M = -2.0
"""The vehicle's height (NED z, m)."""
SWAY_M = 0.02
SWAY_PERIOD_S = 4.0
"""The vehicle sways fore and aft by +-2 cm over 4 s (3 cm/s at most): the object moves under
the arm, and the arm with it."""


def test_each_goal_stays_on_an_object_the_vehicle_flies_along_with():
    settings = controller_settings()
    arm = default_arm()
    run = Run().booted()
    run.level_flight()
    start = run.now
    rng = random.Random(11)

    w = 2.0 * math.pi / SWAY_PERIOD_S

    def vehicle_at(t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The vehicle's position and velocity (NED, m and m/s) at companion time ``t`` (s)."""
        dt = t - start
        position = (SWAY_M * math.sin(w * dt), VELOCITY_M_S[1] * dt, HEIGHT_M)
        return position, (SWAY_M * w * math.cos(w * dt), VELOCITY_M_S[1], 0.0)

    def object_at(t: float) -> tuple[float, float, float]:
        """The object (NED, m): where the vehicle is on average, and the offset from it."""
        x, y, z = OBJECT_FROM_VEHICLE
        return (x, y + VELOCITY_M_S[1] * (t - start), z + HEIGHT_M)

    errors: list[float] = []
    acts_after_s = settings.actuation_delay_s + 1.5 / settings.hold_rate_hz
    for i in range(500):  # 5 s at 100 Hz
        if i % 3 == 0:  # LOCAL_POSITION_NED at 33 Hz
            run.send(VehiclePosition(run.now - 90.0, *vehicle_at(run.now)))
        if i % 5 == 0:  # vision at 20 Hz, 1 mm noise
            fix = tuple(x + rng.gauss(0.0, 0.001) for x in object_at(run.now))
            run.send(TargetUpdate(GCS, TargetFrame.LOCAL_NED, fix, run.now - 90.0))  # type: ignore[arg-type]
            if len(run.commands()) >= 2:  # the servos a goal behind: they move with it
                run.send(status(run.commands()[-2].joints_rad))
        run.attitude()
        if i >= 250 and i % 5 == 0 and run.commands():  # after 2.5 s: where the goals put it
            then = run.now + acts_after_s
            true_arm = ned_target_to_arm(
                object_at(then), vehicle_at(then)[0], 0, 0, 0, settings.mount
            )
            errors.append(
                math.dist(forward(arm, run.commands()[-1].joints_rad).end_effector, true_arm)
            )
    assert len(errors) >= 40, "the intercept sent goals"
    worst = max(errors)
    assert worst < 0.004, f"a goal {worst * 1e3:.1f} mm from the object"
