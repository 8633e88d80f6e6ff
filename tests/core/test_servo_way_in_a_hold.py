"""A hold sliding along a face of the region: the way the servos take to each goal it sends
(speeds in whole units, goals in whole ticks) keeps every point of the arm inside."""

import math

from payload_ctrl.kinematics import default_arm, default_region
from tests.core.helpers import status
from tests.core.holding import holding
from tests.kinematics.servo_sim import goal_ticks_pose, outside_by, servo_points

ARM = default_arm()
(BOX,) = default_region().allowed
NEAR_THE_FACE = (0.15, 0.0, 0.2)
"""A LEVEL point 5 mm inside the box's +x face: pitching, the hold's goals slide along it (the
straight joint-space line to one of them touches the face where the servos' way passes it by
0.57 mm)."""


def test_a_hold_sliding_along_a_face_never_sends_a_way_that_leaves_the_region():
    run = holding(NEAR_THE_FACE)
    sent = len(run.commands())
    worst = -math.inf
    for k in range(300):  # three seconds of a 15-degree pitch at 0.5 Hz
        run.attitude(pitch=math.radians(15) * math.sin(math.pi * k / 100))
        for cmd in run.commands()[sent:]:
            start = run.ctl.status(run.now).measured_q
            way = servo_points(ARM, start, cmd.joints_rad, cmd.speeds_rad_s)
            worst = max(worst, outside_by(way, BOX))
            run.send(status(goal_ticks_pose(ARM, cmd.joints_rad)))  # the servos got there
        sent = len(run.commands())
    assert sent > 20, "the hold followed the pitch"
    assert worst <= 0.0, f"a way left the region by {worst * 1e3:.3f} mm"
