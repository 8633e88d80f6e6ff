"""The solution choice: every verdict reached, level and tilted flight, ties by travel time."""

import math

import pytest
from hypothesis import assume, given

from payload_ctrl.errors import InvalidInputError
from payload_ctrl.kinematics import (
    Box,
    SolutionVerdict,
    WorkRegion,
    choose_solution,
    default_region,
    forward,
    gravity_in_arm,
)
from payload_ctrl.kinematics.frames import (
    Mount,
    body_to_level,
    gravity_in_body,
    level_to_arm,
    level_to_body,
)
from tests.kinematics.strategies import ARM, joint_angles_within_limits, points_m

REGION = default_region()
DEG = math.radians


def test_out_of_reach_has_no_candidate_and_says_how_far():
    choice = choose_solution(ARM, REGION, (0.5, 0.0, 0.1))
    assert choice.candidates == ()
    assert choice.chosen is None
    assert choice.verdict is SolutionVerdict.OUT_OF_REACH
    assert "out of reach" in choice.reason


@pytest.mark.parametrize("joint", [1, 2, 3])
def test_each_joint_limit_is_named(joint):
    # Poses just outside one limit, everything else comfortable; the region is made huge.
    huge = WorkRegion((Box((-1, -1, -1), (1, 1, 1)),))
    q = [0.2, DEG(50), DEG(-30)]
    lo, hi = ARM.limits[joint - 1]
    q[joint - 1] = hi + DEG(3) if joint != 2 else lo - DEG(3)
    p = forward(ARM, (q[0], q[1], q[2])).end_effector
    choice = choose_solution(ARM, huge, p)
    reasons = [c.reason for c in choice.candidates if c.verdict is SolutionVerdict.JOINT_LIMIT]
    assert any(r.startswith(f"joint {joint} at") for r in reasons)


def shifted(p, d):
    return (p[0] + d, p[1] + d, p[2] + d)


def around(p, half=0.01):
    return Box(shifted(p, -half), shifted(p, half))


Q0 = (0.0, DEG(40), DEG(40))
POSE0 = forward(ARM, Q0)


def reason_of_q0(region):
    choice = choose_solution(ARM, region, POSE0.end_effector)
    (c,) = [c for c in choice.candidates if c.q == pytest.approx(Q0, abs=1e-9)]
    return c.verdict, c.reason


@pytest.mark.parametrize(
    "allowed, expected",
    [
        # a box around the base and joint 3 only: the magnet is out
        (
            lambda: (Box((-0.2, -0.2, 0.0), (0.2, 0.2, POSE0.joint3[2] + 0.01)),),
            "end-effector outside the allowed region",
        ),
        # magnet and joint 2 inside, joint 3 not
        (
            lambda: (around(POSE0.end_effector), around(POSE0.joint2)),
            "joint-3 centre outside the allowed region",
        ),
        # every point inside some box, but the link from joint 2 to joint 3 crosses a gap
        (
            lambda: (around(POSE0.end_effector), around(POSE0.joint2), around(POSE0.joint3)),
            "link joint2-joint3 leaves the allowed region",
        ),
        # joint 2 -> joint 3 covered, the last link crosses a gap
        (
            lambda: (
                around(POSE0.end_effector),
                Box((-0.05, -0.05, 0.0), shifted(POSE0.joint3, 0.01)),
            ),
            "link joint3-end-effector leaves the allowed region",
        ),
    ],
)
def test_region_refusals_name_the_point_or_link(allowed, expected):
    verdict, reason = reason_of_q0(WorkRegion(allowed()))
    assert verdict is SolutionVerdict.REGION
    assert reason == expected


def test_a_link_through_a_keep_out_box_is_refused():
    mid = tuple((a + b) / 2 for a, b in zip(POSE0.joint3, POSE0.end_effector, strict=True))
    bar = around(mid, 0.004)
    bar = Box(bar.lo, bar.hi, "bar")
    huge = Box((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))
    assert reason_of_q0(WorkRegion((huge,), (bar,))) == (
        SolutionVerdict.REGION,
        "link joint3-end-effector enters keep-out box 'bar'",
    )


def test_worse_phi_and_chosen():
    choice = choose_solution(ARM, REGION, (0.10, 0.05, 0.20))
    verdicts = {c.verdict for c in choice.candidates}
    assert SolutionVerdict.WORSE_PHI in verdicts
    best = choice.solution
    assert best is not None
    for c in choice.candidates:
        if c.valid:
            assert best.phi_c_rad <= c.phi_c_rad


def test_equal_phi_goes_to_the_shorter_travel():
    # On the joint-1 axis branches A and B have the same phi; A keeps t1, B turns 180 deg.
    last = (DEG(-80), DEG(90), DEG(-90))
    choice = choose_solution(ARM, REGION, (0.0, 0.0, 0.25), last_q=last)
    by = {c.branch: c for c in choice.candidates}
    assert by["A-"].phi_c_rad == pytest.approx(by["B-"].phi_c_rad, abs=1e-12)
    assert (
        by["B-"].verdict is SolutionVerdict.LONGER_TRAVEL
        or by["B+"].verdict is SolutionVerdict.LONGER_TRAVEL
    )
    assert choice.solution is not None
    assert choice.solution.branch.startswith("A")
    assert choice.solution.travel_s < by["B+"].travel_s


def test_level_flight_phi_c_is_abs_phi():
    for c in choose_solution(ARM, REGION, (0.05, 0.05, 0.25)).candidates:
        assert c.phi_c_rad == pytest.approx(abs(c.phi_rad), abs=1e-9)


def test_twenty_degrees_of_roll_changes_the_choice():
    target = (0.023, 0.031, 0.291)
    level = choose_solution(ARM, REGION, target)
    tilted = choose_solution(ARM, REGION, target, gravity=gravity_in_arm(DEG(20), 0.0))
    assert level.chosen is not None
    assert tilted.chosen is not None
    assert level.chosen != tilted.chosen


@given(joint_angles_within_limits())
def test_tilted_choice_minimises_phi_c(q):
    p = forward(ARM, q).end_effector
    g = gravity_in_arm(DEG(20), DEG(-5))
    choice = choose_solution(ARM, REGION, p, gravity=g)
    valid = [c for c in choice.candidates if c.valid]
    assume(valid)
    best = choice.solution
    assert best is not None
    assert best.phi_c_rad <= min(c.phi_c_rad for c in valid) + 1e-9
    # phi_c really is the angle between the last link and gravity
    t1, t2, t3 = best.q
    u = (math.cos(t1) * math.cos(t2 + t3), math.sin(t1) * math.cos(t2 + t3), math.sin(t2 + t3))
    assert math.cos(best.phi_c_rad) == pytest.approx(
        sum(a * b for a, b in zip(u, g, strict=True)), abs=1e-9
    )


@given(joint_angles_within_limits())
def test_every_candidate_puts_the_magnet_on_the_target(q):
    p = forward(ARM, q).end_effector
    # At full stretch (t3 = 0) acos is ill-conditioned: ~sqrt(eps) * 0.25 m, a few nanometres.
    for c in choose_solution(ARM, REGION, p).candidates:
        assert forward(ARM, c.q).end_effector == pytest.approx(p, abs=2e-8)
        assert c.ee_m == pytest.approx(p, abs=2e-8)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"target_m": (float("nan"), 0.0, 0.2)},
        {"target_m": (0.0, float("inf"), 0.2)},
        {"target_m": (0.0, 0.0, 0.2), "last_q": (0.0, float("nan"), 0.0)},
        {"target_m": (0.0, 0.0, 0.2), "gravity": (0.0, 0.0, 2.0)},
        {"target_m": (0.0, 0.0, 0.2), "gravity": (0.0, float("nan"), 1.0)},
    ],
)
def test_bad_numbers_are_refused(kwargs):
    with pytest.raises(InvalidInputError):
        choose_solution(ARM, REGION, **kwargs)


@given(points_m(), joint_angles_within_limits())
def test_level_and_body_frames_round_trip(p, q):
    roll, pitch = q[0] / 4, q[2] / 4
    assert body_to_level(level_to_body(p, roll, pitch), roll, pitch) == pytest.approx(p, abs=1e-12)


@given(joint_angles_within_limits())
def test_gravity_is_the_level_down_vector_in_the_body(q):
    roll, pitch = q[0] / 4, q[2] / 4
    assert level_to_body((0.0, 0.0, 1.0), roll, pitch) == pytest.approx(
        gravity_in_body(roll, pitch), abs=1e-12
    )


def test_a_level_target_below_a_rolled_vehicle_moves_sideways_in_the_body():
    # Rolled right by 20 deg, a point straight below is to the body's right (+Y).
    v = level_to_arm((0.0, 0.0, 0.25), DEG(20), 0.0)
    assert v[1] == pytest.approx(0.25 * math.sin(DEG(20)))
    assert v[2] == pytest.approx(0.25 * math.cos(DEG(20)))


def test_mount_rotation_and_offset():
    mount = Mount.from_rpy((0.1, 0.0, 0.05), 0.0, 0.0, math.pi / 2)
    # The arm's X axis points along the body's Y axis.
    assert mount.vector_to_arm((0.0, 1.0, 0.0)) == pytest.approx((1.0, 0.0, 0.0), abs=1e-12)
    assert mount.body_to_arm((0.1, 0.2, 0.05)) == pytest.approx((0.2, 0.0, 0.0), abs=1e-12)
