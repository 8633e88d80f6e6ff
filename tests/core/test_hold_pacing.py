"""A hold's joints are paced to reach each goal when the next one takes over, each at its own
speed: the arm moves on with the target instead of dashing to each goal and waiting there."""

import math

from payload_ctrl.kinematics import default_arm
from payload_ctrl.kinematics.arm import SPEED_UNIT_RAD_S
from tests.core.helpers import status
from tests.core.holding import holding
from tests.kinematics.servo_sim import goal_ticks_pose

ARM = default_arm()
POINT = (0.10, 0.0, 0.22)


def test_each_joint_of_a_hold_arrives_when_the_next_goal_takes_over_not_before():
    run = holding(POINT)
    period = 1.0 / run.ctl.settings.hold_rate_hz
    sent = len(run.commands())
    arrivals = []
    for k in range(200):  # a slow roll (+-5 deg at 0.25 Hz): no joint needs its cap
        run.attitude(roll=math.radians(5) * math.sin(2 * math.pi * 0.25 * k * 0.01))
        for cmd in run.commands()[sent:]:
            start = run.ctl.status(run.now).measured_q
            goal = goal_ticks_pose(ARM, cmd.joints_rad)
            for a, g, v, cap in zip(
                start, goal, cmd.speeds_rad_s, ARM.max_speeds_rad_s, strict=True
            ):
                assert v <= cap + SPEED_UNIT_RAD_S / 2
                if abs(g - a) > 2 * SPEED_UNIT_RAD_S * period:  # a joint that moves at all
                    arrivals.append(abs(g - a) / v)
            run.send(status(goal))
        sent = len(run.commands())
    assert len(arrivals) > 20, "the hold followed the roll"
    arrivals.sort()
    median = arrivals[len(arrivals) // 2]
    assert median >= 0.8 * period, f"joints arrive {median * 1e3:.0f} ms after a goal is sent"
