"""The status's roll and pitch are the attitude the core turns level targets with."""

import math

from payload_ctrl.app.snapshot import arm_status_snapshot
from payload_ctrl.core.events import MoveRequest, TargetFrame
from payload_ctrl.kinematics.frames import body_to_level
from tests.core.helpers import GCS, Run, status


def test_a_level_move_to_the_measured_point_turned_with_the_status_attitude_stays_put():
    run = Run().booted()
    for _ in range(60):
        run.attitude(roll=math.radians(15), pitch=math.radians(-5))
    snap = arm_status_snapshot(run.ctl.status(run.now))
    assert math.isclose(snap.roll_rad, math.radians(15), abs_tol=1e-3)
    assert math.isclose(snap.pitch_rad, math.radians(-5), abs_tol=1e-3)
    # a ground station's level point of the measured end effector, from the status alone
    level = body_to_level(snap.end_effector_m, snap.roll_rad, snap.pitch_rad)
    run.send(MoveRequest(1, GCS, TargetFrame.LEVEL, level))
    run.tick()
    (goal,) = [c.joints_rad for c in run.commands()]
    assert all(abs(g - q) < 1e-3 for g, q in zip(goal, snap.joints_rad, strict=True))


def test_no_attitude_or_a_stale_one_is_nan_in_the_status():
    run = Run().booted()
    snap = arm_status_snapshot(run.ctl.status(run.now))
    assert math.isnan(snap.roll_rad) and math.isnan(snap.pitch_rad)
    run.level_flight()
    assert arm_status_snapshot(run.ctl.status(run.now)).roll_rad == 0.0
    run.send(status(), 1.0)  # attitude older than attitude_stale_s (0.5 s)
    snap = arm_status_snapshot(run.ctl.status(run.now))
    assert math.isnan(snap.roll_rad) and math.isnan(snap.pitch_rad)
