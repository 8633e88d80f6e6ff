"""The path check's parts: the sweep bound, keep-outs, the safe part of a refused line (the
way the servos take against dense sampling: test_servo_way.py)."""

import math

import numpy as np
from hypothesis import given, settings

from payload_ctrl.kinematics import Box, WorkRegion, default_region, forward_batch
from payload_ctrl.kinematics.path import (
    path_violation,
    safe_part_of_line,
    sweep_rate_m,
)
from payload_ctrl.kinematics.starts import WayStarts
from tests.kinematics.strategies import ARM, joint_angles_within_limits

REGION = default_region()


def dense_points(q_from, q_to, n=3001):
    s = np.linspace(0.0, 1.0, n)[:, None]
    q = np.asarray(q_from) + s * (np.asarray(q_to) - np.asarray(q_from))
    return forward_batch(ARM, q)  # (n, 3, 3): joint 2, joint 3, end-effector


@given(joint_angles_within_limits(), joint_angles_within_limits())
def test_the_sweep_bound_holds(q_from, q_to):
    pts = dense_points(q_from, q_to, n=201)
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=-1).max()
    bound = sweep_rate_m(ARM, tuple(b - a for a, b in zip(q_from, q_to, strict=True)))
    assert steps <= bound / 200 + 1e-12


@given(joint_angles_within_limits(), joint_angles_within_limits())
def test_the_curvature_bound_the_check_near_a_face_relies_on_holds(q_from, q_to):
    """Along ``q + s dq`` no coordinate of a point has a second derivative above ``2 W S``
    (``W`` the summed joint travel, ``S`` the sweep bound): path_violation's ``e``."""
    n = 401
    pts = dense_points(q_from, q_to, n=n)
    second = np.abs(np.diff(pts, n=2, axis=0)).max() * (n - 1) ** 2
    dq = tuple(b - a for a, b in zip(q_from, q_to, strict=True))
    bound = 2.0 * sum(map(abs, dq)) * sweep_rate_m(ARM, dq)
    assert second <= bound * (1 + 1e-6) + 1e-9  # rounding of the differences: ~1e-16 n^2


def test_a_keep_out_between_two_safe_poses_is_found():
    q_from, q_to = (
        (-0.6, math.radians(70), math.radians(-10)),
        (0.6, math.radians(70), math.radians(-10)),
    )
    mid = forward_batch(ARM, np.array([(0.0, math.radians(70), math.radians(-10))]))[0, 2]
    post = Box(tuple(mid - 0.004), tuple(mid + 0.004), "post")
    region = WorkRegion(REGION.allowed, (post,))
    assert path_violation(ARM, REGION, q_from, q_to) is None
    why = path_violation(ARM, region, q_from, q_to)
    assert why is not None and "keep-out box 'post'" in why


@settings(max_examples=150, deadline=None)
@given(joint_angles_within_limits(), joint_angles_within_limits())
def test_part_of_a_refused_line_is_on_it_and_its_way_is_safe(q_from, q_to):
    part = safe_part_of_line(ARM, REGION, WayStarts(q_from), q_to)
    if part is None:
        return
    assert path_violation(ARM, REGION, q_from, part, include_start=False) is None
    # on the segment: the same fraction of the way for every joint
    d = np.asarray(q_to) - np.asarray(q_from)
    s = float(np.dot(np.asarray(part) - np.asarray(q_from), d) / np.dot(d, d))
    assert 0.0 < s <= 1.0
    assert np.allclose(np.asarray(q_from) + s * d, part, atol=1e-12)


def test_a_line_to_a_pose_outside_the_box_is_followed_only_while_inside():
    start = ARM.park_rad
    outside = (0.0, 0.0, 0.0)  # stretched straight out: the magnet 0.273 m forward, box 0.155
    assert path_violation(ARM, REGION, start, outside) is not None
    part = safe_part_of_line(ARM, REGION, WayStarts(start), outside)
    assert part is not None, "the park pose is well inside: some of the way is safe"
    assert part != outside
    assert path_violation(ARM, REGION, start, part) is None
