"""The board scheduler never loses a magnet action: not to a newer goal, not to the wire's pace."""

from payload_ctrl.core.events import BoardCommandOut, MagnetAction, MagnetCommandOut
from payload_ctrl.core.scheduler import BoardScheduler

Q = (0.0, 1.0, -1.0)
V = (1.0, 1.0, 1.0)


def test_a_goal_that_replaces_a_pending_grab_carries_the_grab():
    sched = BoardScheduler(frame_bytes=24, baud=9600)  # 25 ms a frame
    assert sched.poll(0.0) is None
    sched.submit(BoardCommandOut(1, Q, V, MagnetAction.KEEP))
    assert sched.poll(0.0) is not None  # the wire is busy until 0.025 s
    sched.submit(BoardCommandOut(2, Q, V, MagnetAction.GRAB))
    sched.submit(BoardCommandOut(3, (0.1, 1.0, -1.0), V, MagnetAction.KEEP))
    assert sched.poll(0.01) is None
    out = sched.poll(0.03)
    assert isinstance(out, BoardCommandOut)
    assert (out.seq, out.joints_rad, out.magnet) == (3, (0.1, 1.0, -1.0), MagnetAction.GRAB)
    assert sched.counters().replaced == 1


def test_a_magnet_command_goes_before_a_pending_goal():
    sched = BoardScheduler(frame_bytes=24, baud=9600)
    sched.submit(BoardCommandOut(1, Q, V, MagnetAction.KEEP))
    sched.submit_magnet(MagnetCommandOut(2, MagnetAction.RELEASE))
    assert sched.poll(0.0) == MagnetCommandOut(2, MagnetAction.RELEASE)
    assert sched.poll(0.01) is None
    assert sched.poll(0.03) == BoardCommandOut(1, Q, V, MagnetAction.KEEP)
