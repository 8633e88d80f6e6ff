"""A park from a pose beside a face whose straight way home crosses it brings the joints home one
at a time, every leg checked, instead of being refused (the arm would stay out at landing)."""

import random

from hypothesis import example, given, settings
from hypothesis import strategies as st

from payload_ctrl.core.decision import DETOUR_CLEARANCE_M, plan_way, way_home
from payload_ctrl.core.events import ArmState, ParkRequest, RequestState
from payload_ctrl.kinematics import default_region
from payload_ctrl.kinematics.arm import default_arm
from payload_ctrl.kinematics.path import path_violation
from payload_ctrl.kinematics.starts import WayStarts
from payload_ctrl.vectors import Vec3
from tests.core.helpers import GCS, PARK, Run, status

ARM, REGION = default_arm(), default_region()


def _inside(q: Vec3) -> bool:
    return path_violation(ARM, REGION, q, q) is None


def _beside_a_face() -> Vec3:
    """A safe pose whose straight joint-space way home leaves the region (seeded search)."""
    rng = random.Random(20261224)
    while True:
        q = (rng.uniform(-2.5, 2.5), rng.uniform(-2.5, 2.5), rng.uniform(-2.5, 2.5))
        straight = path_violation(ARM, REGION, q, PARK)
        if (
            _inside(q)
            and straight is not None
            and not isinstance(way_home(ARM, REGION, WayStarts(q)), str)
        ):
            return q


def _legs_safe(start: Vec3, way: tuple[Vec3, ...]) -> bool:
    legs = zip((start, *way[:-1]), way, strict=True)
    return all(path_violation(ARM, REGION, a, b) is None for a, b in legs)


angle = st.floats(-2.6, 2.6, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(angle, angle, angle)
@example(0.0, 1.015625, 0.0)  # a detour that keeps the region, but not the clearance
def test_every_way_home_ends_parked_and_each_of_its_legs_stays_in_the_region(a, b, c):
    start = (a, b, c)
    way = way_home(ARM, REGION, WayStarts(start))
    if isinstance(way, str):
        assert way.startswith("no safe way home")
        assert path_violation(ARM, REGION, start, PARK) is not None
        return
    assert way[-1] == PARK and _legs_safe(start, way)
    # one joint at a time, each leg moving a joint not yet home, clear of every face by the
    # horn's compliance band but where it starts
    if len(way) > 1:
        clear = REGION.inset(DETOUR_CLEARANCE_M)
        legs = zip((start, *way[:-1]), way, strict=True)
        assert all(
            path_violation(ARM, clear, a, b, include_start=k > 0) is None
            for k, (a, b) in enumerate(legs)
        )
        for a_q, b_q in zip((start, *way[:-1]), way, strict=True):
            assert sum(x != y for x, y in zip(a_q, b_q, strict=True)) == 1


def test_a_move_whose_straight_way_is_refused_goes_home_a_joint_at_a_time_and_on():
    start = _beside_a_face()
    rng = random.Random(7)
    while True:  # a goal the park pose reaches straight, the start not
        goal = (rng.uniform(-1.5, 1.5), rng.uniform(0.0, 2.5), rng.uniform(-2.5, 0.0))
        from_park = path_violation(ARM, REGION, PARK, goal)
        if from_park is None and path_violation(ARM, REGION, start, goal) is not None:
            break
    way = plan_way(ARM, REGION, WayStarts(start), goal)
    assert not isinstance(way, str), way
    assert way[-1] == goal
    assert PARK in way and _legs_safe(start, way)


def test_a_park_beside_a_face_goes_home_a_joint_at_a_time_and_parks():
    start = _beside_a_face()
    run = Run().booted(status(start))
    run.send(ParkRequest(2, GCS))
    run.tick()
    assert run.last_state(2) is RequestState.IN_PROGRESS, run.texts()
    sent = [c.joints_rad for c in run.commands()]
    assert sent[-1] != PARK  # the first leg, not the straight way home
    for _ in range(3):
        run.send(status(run.commands()[-1].joints_rad), 0.2)
        run.tick()
    goals = [c.joints_rad for c in run.commands()][len(sent) - 1 :]
    assert goals[-1] == PARK and _legs_safe(start, tuple(goals))
    assert run.last_state(2) is RequestState.DONE
    assert run.ctl.arm_state is ArmState.PARKED
