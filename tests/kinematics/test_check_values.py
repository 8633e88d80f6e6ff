"""The thesis's check values (docs/kinematics.md): forward kinematics and the four solutions of
(2, 0, 300) mm."""

import math

import pytest

from payload_ctrl.kinematics import (
    SolutionVerdict,
    choose_solution,
    default_arm,
    default_region,
    forward,
    inverse,
)

ARM = default_arm()
DEG = math.radians


def mm(p: tuple[float, float, float]) -> tuple[float, ...]:
    return tuple(v * 1000.0 for v in p)


def test_fk_at_zero_is_arm_stretched_forward():
    assert mm(forward(ARM, (0.0, 0.0, 0.0)).end_effector) == pytest.approx((273, 0, 56), abs=1e-9)


def test_fk_at_45_45_45():
    ee = mm(forward(ARM, (DEG(45), DEG(45), DEG(45))).end_effector)
    assert ee == pytest.approx((91.263, 91.263, 262.066), abs=5e-4)


def test_four_solutions_of_2_0_300_mm():
    sols = inverse(ARM, 0.002, 0.0, 0.300)
    got = [(s.label, tuple(math.degrees(v) for v in s.q)) for s in sols]
    expected = [
        ("A-", (0, 104.353, -23.666)),
        ("A+", (0, 85.485, 23.666)),
        ("B-", (180, 104.931, -22.775)),
        ("B+", (180, 86.769, 22.775)),
    ]
    assert [g[0] for g in got] == [e[0] for e in expected]
    for (_, q), (_, q_exp) in zip(got, expected, strict=True):
        assert q == pytest.approx(q_exp, abs=5e-4)


def test_choice_for_2_0_300_mm_takes_the_second():
    choice = choose_solution(ARM, default_region(), (0.002, 0.0, 0.300))
    assert choice.chosen == 1
    sol = choice.solution
    assert sol is not None
    assert math.degrees(sol.phi_rad) == pytest.approx(-19.15, abs=5e-3)
    verdicts = [c.verdict for c in choice.candidates]
    assert verdicts == [
        SolutionVerdict.JOINT_LIMIT,
        SolutionVerdict.CHOSEN,
        SolutionVerdict.JOINT_LIMIT,
        SolutionVerdict.JOINT_LIMIT,
    ]
    # The 4th solution is the thesis's other survivor; our servo range refuses its t1 = 180 deg.
    assert "joint 1" in choice.candidates[3].reason
    assert math.degrees(choice.candidates[3].phi_rad) == pytest.approx(-19.54, abs=5e-3)
