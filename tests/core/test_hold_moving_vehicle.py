"""A hold on a LOCAL_NED point while the vehicle flies: each goal is where the point will be in
the arm frame when the goal acts, the vehicle dead-reckoned to that moment as the attitude is
predicted to it (it was dead-reckoned only to the actuation delay: a goal a re-solve period
behind, 10 mm at 0.2 m/s)."""

from __future__ import annotations

import math

from payload_ctrl.core.events import (
    MagnetAction,
    MoveRequest,
    RequestState,
    TargetFrame,
    VehiclePosition,
)
from payload_ctrl.core.targets import ned_target_to_arm
from payload_ctrl.kinematics import default_arm, forward
from tests.core.helpers import GCS, Run, status
from tests.kinematics.servo_sim import goal_ticks_pose
from tests.settings import controller_settings

SPEED_M_S = 0.2
"""The vehicle's ground speed, east (m/s)."""
HEIGHT_M = 0.24
"""The vehicle's height over the point's level (m)."""
POINT = (0.10, 0.12, 0.0)
"""The held point (LOCAL_NED, m): 0.12 m to the vehicle's right at the start, as far to its
left at the end."""


def test_each_goal_holds_the_point_where_it_will_be_when_the_goal_acts():
    settings = controller_settings()
    arm = default_arm()
    run = Run().booted()
    run.level_flight()
    start = run.now

    def vehicle_at(t: float) -> tuple[float, float, float]:
        """Where the vehicle truly is at companion time ``t`` (s)."""
        return (0.0, SPEED_M_S * (t - start), -HEIGHT_M)

    def fly(seconds: float) -> None:
        for k in range(round(seconds / 0.01)):
            if k % 10 == 0:  # LOCAL_POSITION_NED at 10 Hz
                run.send(VehiclePosition(run.now - 90.0, vehicle_at(run.now), (0, SPEED_M_S, 0)))
            if run.commands():  # the servos at each goal's ticks at once
                run.send(status(goal_ticks_pose(arm, run.commands()[-1].joints_rad)))
            run.attitude()

    fly(0.2)
    run.send(MoveRequest(1, GCS, TargetFrame.LOCAL_NED, POINT, MagnetAction.KEEP, True))
    fly(0.5)
    assert run.last_state(1) is RequestState.DONE
    sent_from = len(run.outputs)
    fly(0.5)
    goals = [(t, o) for t, o in run.outputs[sent_from:] if o in run.commands()]
    assert len(goals) >= 8, "the hold re-solved and sent goals as the vehicle flew"
    acts_after_s = settings.actuation_delay_s + 1.0 / settings.hold_rate_hz
    worst = 0.0
    for t, cmd in goals:
        expected = ned_target_to_arm(POINT, vehicle_at(t + acts_after_s), 0, 0, 0, settings.mount)
        worst = max(worst, math.dist(forward(arm, cmd.joints_rad).end_effector, expected))
    assert worst < 0.002, f"a goal {worst * 1e3:.1f} mm from where the point is when it acts"
