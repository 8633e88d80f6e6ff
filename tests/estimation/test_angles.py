"""Quaternion <-> Euler and body <-> Euler rates: round trips, pymavlink's conversion, calculus."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.quaternion import QuaternionBase

from payload_ctrl.errors import InvalidInputError
from payload_ctrl.estimation.angles import (
    body_rates_to_euler_rates,
    euler_rates_to_body_rates,
    euler_to_quaternion,
    quaternion_to_euler,
    wrap_angle,
)
from payload_ctrl.kinematics.frames import rotation_rpy

angle = st.floats(-math.pi, math.pi, allow_nan=False)
pitch_away_from_lock = st.floats(-1.55, 1.55)
rate = st.floats(-10.0, 10.0)


@given(angle, pitch_away_from_lock, angle)
def test_euler_quaternion_round_trip(roll: float, pitch: float, yaw: float):
    q = euler_to_quaternion(roll, pitch, yaw)
    assert math.isclose(sum(c * c for c in q), 1.0, abs_tol=1e-12)
    r, p, y = quaternion_to_euler(*q)
    assert abs(wrap_angle(r - roll)) < 1e-9
    assert p == pytest.approx(pitch, abs=1e-9)
    assert abs(wrap_angle(y - yaw)) < 1e-9


@given(
    st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(lambda q: sum(c * c for c in q) > 1e-4),
    st.floats(0.01, 100.0),
)
def test_quaternion_to_euler_is_pymavlinks_and_ignores_scale_and_sign(q, scale: float):
    norm = math.sqrt(sum(c * c for c in q))
    unit = QuaternionBase([c / norm for c in q])
    expected = unit.euler
    for candidate in ([c * scale for c in q], [-c * scale for c in q]):
        r, p, y = quaternion_to_euler(*candidate)
        # The same rotation, even at gimbal lock where roll and yaw are not unique.
        assert np.allclose(np.array(rotation_rpy(r, p, y)), unit.dcm, atol=1e-6)
        if abs(expected[1]) < 1.5:
            assert abs(wrap_angle(r - expected[0])) < 1e-7
            assert p == pytest.approx(expected[1], abs=1e-7)
            assert abs(wrap_angle(y - expected[2])) < 1e-7


@given(angle, pitch_away_from_lock, angle)
def test_quaternion_rotation_is_the_kinematics_rpy_rotation(roll: float, pitch: float, yaw: float):
    dcm = QuaternionBase(list(euler_to_quaternion(roll, pitch, yaw))).dcm
    assert np.allclose(dcm, np.array(rotation_rpy(roll, pitch, yaw)), atol=1e-12)


@pytest.mark.parametrize(
    "q", [(0.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 1.0), (1.0, math.inf, 0.0, 0.0)]
)
def test_unusable_quaternion_is_refused(q):
    with pytest.raises(InvalidInputError):
        quaternion_to_euler(*q)


@given(angle, pitch_away_from_lock, rate, rate, rate)
def test_rate_conversions_are_inverses(roll, pitch, p, q, r):
    back = euler_rates_to_body_rates(roll, pitch, *body_rates_to_euler_rates(roll, pitch, p, q, r))
    assert back == pytest.approx((p, q, r), abs=1e-9)


def rodrigues(w: np.ndarray, h: float) -> np.ndarray:
    """Rotation by the body rate vector ``w`` (rad/s) during ``h`` (s)."""
    theta = float(np.linalg.norm(w)) * h
    if theta == 0.0:
        return np.eye(3)
    k = w / np.linalg.norm(w)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    rotation: np.ndarray = np.eye(3) + math.sin(theta) * K + (1 - math.cos(theta)) * K @ K
    return rotation


def euler_of(rot: np.ndarray) -> tuple[float, float, float]:
    return (
        math.atan2(rot[2, 1], rot[2, 2]),
        math.asin(max(-1.0, min(1.0, -rot[2, 0]))),
        math.atan2(rot[1, 0], rot[0, 0]),
    )


@given(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(-3.0, 3.0), rate, rate, rate)
def test_body_rates_give_the_derivative_of_the_euler_angles(roll, pitch, yaw, p, q, r):
    # Rotate the body by its own rates for a short time: the Euler angles move by the rates.
    h = 1e-6
    R0 = np.array(rotation_rpy(roll, pitch, yaw))
    R1 = R0 @ rodrigues(np.array([p, q, r]), h)
    e0, e1 = euler_of(R0), euler_of(R1)
    numeric = [wrap_angle(b - a) / h for a, b in zip(e0, e1, strict=True)]
    analytic = body_rates_to_euler_rates(roll, pitch, p, q, r)
    assert analytic == pytest.approx(numeric, abs=1e-3 * (1 + abs(p) + abs(q) + abs(r)))


def test_roll_and_yaw_rates_are_undefined_at_gimbal_lock():
    roll_rate, pitch_rate, yaw_rate = body_rates_to_euler_rates(0.3, math.pi / 2, 0.1, 0.2, 0.3)
    assert math.isnan(roll_rate) and math.isnan(yaw_rate)
    assert pitch_rate == pytest.approx(0.2 * math.cos(0.3) - 0.3 * math.sin(0.3))


@given(st.floats(-1e6, 1e6))
def test_wrap_angle_range_and_equivalence(a: float):
    w = wrap_angle(a)
    assert -math.pi <= w < math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-6)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-6)
