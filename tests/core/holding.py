"""A core holding a level point, its board reporting the servos at each goal's ticks."""

from payload_ctrl.core.events import MagnetAction, MoveRequest, RequestState, TargetFrame
from payload_ctrl.kinematics import default_arm
from tests.core.helpers import GCS, Run, status
from tests.kinematics.servo_sim import goal_ticks_pose

ARM = default_arm()


def holding(point_level_m) -> Run:
    """A booted core that moved to ``point_level_m`` (LEVEL, m) with a hold and holds it."""
    run = Run().booted()
    run.level_flight()
    run.send(MoveRequest(1, GCS, TargetFrame.LEVEL, point_level_m, MagnetAction.KEEP, True))
    run.tick()
    for cmd in run.commands():
        run.send(status(goal_ticks_pose(ARM, cmd.joints_rad)), 0.5)
    run.tick()
    assert run.last_state(1) is RequestState.DONE
    return run
