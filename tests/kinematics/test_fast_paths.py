"""Every fast path of the region check agrees with the general one.

The fast paths: ``WorkRegion.pose_safe`` for one box, the adaptive step of ``path_violation`` for
one box, the inline forward kinematics of ``choose_solution`` and the numpy batch forms
(``pose_safe_batch``, ``feasible_batch``). The general path: ``pose_violation`` (points and
segments against every box) and a region of several boxes, which no fast path takes.

Boxes are drawn around chosen points of the arm (some of joint 2, joint 3 and the end-effector,
sometimes exactly on a face), so that one point is outside while the others are inside.
"""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from payload_ctrl.kinematics import (
    Box,
    SolutionVerdict,
    WorkRegion,
    choose_solution,
    default_region,
    forward,
    forward_batch,
)
from payload_ctrl.kinematics.choice import feasible_batch
from payload_ctrl.kinematics.inverse import inverse_batch
from payload_ctrl.kinematics.path import MAX_STEP_M, path_violation, servo_goal
from payload_ctrl.vectors import Vec3
from tests.kinematics.strategies import ARM, any_joint_angles, joint_angles_within_limits

POINTS = ("joint 2", "joint 3", "end-effector")


def _points(q: Vec3) -> tuple[Vec3, Vec3, Vec3]:
    pose = forward(ARM, q)
    return pose.joint2, pose.joint3, pose.end_effector


def _bounding_box(points: list[Vec3], margins: list[float], name: str = "box") -> Box:
    """The box around ``points`` grown by ``margins`` (six faces: -x +x -y +y -z +z, m)."""
    lo = [min(p[i] for p in points) - margins[2 * i] for i in range(3)]
    hi = [max(p[i] for p in points) + margins[2 * i + 1] for i in range(3)]
    for i in range(3):
        if hi[i] <= lo[i]:
            hi[i] = lo[i] + 1e-3
    return Box((lo[0], lo[1], lo[2]), (hi[0], hi[1], hi[2]), name)


def _batch_points(batch: np.ndarray) -> tuple[Vec3, Vec3, Vec3]:
    """Joint 2, joint 3 and the end-effector of the first pose of a ``forward_batch``."""
    j2, j3, ee = (tuple(float(v) for v in batch[0, k]) for k in range(3))
    return j2, j3, ee  # type: ignore[return-value]


def _two_box(region: WorkRegion) -> WorkRegion:
    """The same region written so that no one-box fast path applies (the box twice)."""
    return WorkRegion(region.allowed + region.allowed, region.keep_out)


def _grown(box: Box, by: float) -> Box:
    lo = (box.lo[0] - by, box.lo[1] - by, box.lo[2] - by)
    return Box(lo, (box.hi[0] + by, box.hi[1] + by, box.hi[2] + by), box.name)


margin = st.one_of(st.just(0.0), st.floats(0.0, 0.003), st.floats(0.0, 0.1))
"""A face's distance from the points it bounds (m): exactly on it, close, or anywhere."""
clear_margin = st.floats(1e-7, 0.1)
"""Not on the face: for checks that compute the points again (their last bits may differ)."""


@st.composite
def box_around(draw: st.DrawFn, q: Vec3, margins: st.SearchStrategy[float] = margin) -> Box:
    """A box around some of the three points of pose ``q``."""
    chosen = draw(st.lists(st.sampled_from(range(3)), min_size=1, max_size=3, unique=True))
    pts = _points(q)
    return _bounding_box([pts[i] for i in chosen], draw(st.lists(margins, min_size=6, max_size=6)))


@st.composite
def pose_and_box(draw: st.DrawFn) -> tuple[Vec3, Box]:
    q = draw(any_joint_angles())
    return q, draw(box_around(q))


def _general_pose_safe(region: WorkRegion, q: Vec3) -> bool:
    return _two_box(region).pose_violation(*_points(q)) is None


# ---------------------------------------------------------------- WorkRegion.pose_safe


def test_joint_3_outside_the_box_with_joint_2_and_the_end_effector_inside_is_unsafe():
    q = (0.0, math.radians(80), math.radians(-100))  # the elbow high, the magnet low
    j2, j3, ee = _points(q)
    box = _bounding_box([j2, ee], [0.005] * 6)
    assert not box.contains(j3) and box.contains(j2) and box.contains(ee)
    region = WorkRegion((box,))
    assert region.pose_violation(j2, j3, ee) == "joint-3 centre outside the allowed region"
    assert not region.pose_safe(j2, j3, ee)
    assert not region.pose_safe_batch(forward_batch(ARM, np.array([q])))[0]


_GRID = [
    (t1, t2, t3)
    for t1 in (0.0, 0.7, -0.7, 2.0, -2.0, 3.0)
    for t2 in (-1.2, -0.5, 0.2, 0.8, 1.4, 2.2, 2.9)
    for t3 in (-2.5, -1.6, -0.8, 0.4, 1.2, 2.5)
]


def _pose_with_a_lone_extreme(point: int, axis: int, upper: bool) -> Vec3:
    """A pose whose ``point`` lies more than 2 mm beyond the other two along ``axis``."""
    sign = 1.0 if upper else -1.0
    for q in _GRID:
        pts = _points(q)
        v = sign * pts[point][axis]
        if all(v > sign * p[axis] + 0.002 for i, p in enumerate(pts) if i != point):
            return q
    raise AssertionError(f"no pose in the grid puts {POINTS[point]} alone beyond the others")


@pytest.mark.parametrize("outside", range(3))
@pytest.mark.parametrize("face", range(6))
def test_each_point_alone_beyond_each_face_is_unsafe(outside, face):
    """One point 1 mm beyond one face, the other two inside: every path says unsafe."""
    axis, upper = divmod(face, 2)
    q = _pose_with_a_lone_extreme(outside, axis, bool(upper))
    pts = _points(q)
    box = _bounding_box(list(pts), [0.02] * 6)
    lo, hi = list(box.lo), list(box.hi)
    if upper:
        hi[axis] = pts[outside][axis] - 0.001
    else:
        lo[axis] = pts[outside][axis] + 0.001
    region = WorkRegion((Box((lo[0], lo[1], lo[2]), (hi[0], hi[1], hi[2])),))
    inside = [i for i in range(3) if region.allowed[0].contains(pts[i])]
    assert sorted([*inside, outside]) == [0, 1, 2]
    assert region.pose_violation(*pts) is not None
    assert not region.pose_safe(*pts)
    assert not region.pose_safe_batch(forward_batch(ARM, np.array([q])))[0]
    assert path_violation(ARM, region, q, q) is not None
    assert path_violation(ARM, _two_box(region), q, q) is not None


@settings(max_examples=300, deadline=None)
@given(pose_and_box(), st.booleans())
@example(((0.0, math.radians(80), math.radians(-100)), Box((-1, -1, -1), (1, 1, 1))), False)
def test_the_one_box_fast_path_agrees_with_the_general_check(case, with_keep_out):
    q, box = case
    keep_out = (Box((0.5, 0.5, 0.5), (0.6, 0.6, 0.6), "far"),) if with_keep_out else ()
    region = WorkRegion((box,), keep_out)
    pts = _points(q)
    general = _general_pose_safe(region, q)
    assert region.pose_safe(*pts) == general
    assert (region.pose_violation(*pts) is None) == general
    batch = forward_batch(ARM, np.array([q]))  # numpy's points may differ in their last bits
    batch_pts = _batch_points(batch)
    general_b = _two_box(region).pose_violation(*batch_pts) is None
    assert bool(region.pose_safe_batch(batch)[0]) == general_b
    assert bool(_two_box(region).pose_safe_batch(batch)[0]) == general_b


@settings(max_examples=150, deadline=None)
@given(any_joint_angles(), st.data())
def test_several_boxes_and_keep_outs_agree_between_scalar_and_batch(q, data):
    allowed = tuple(data.draw(box_around(q)) for _ in range(data.draw(st.integers(1, 3))))
    keep_out = tuple(data.draw(box_around(q)) for _ in range(data.draw(st.integers(0, 2))))
    region = WorkRegion(allowed, keep_out)
    batch = forward_batch(ARM, np.array([q]))
    pts = _batch_points(batch)
    scalar = region.pose_violation(*pts) is None
    assert region.pose_safe(*pts) == scalar
    assert bool(region.pose_safe_batch(batch)[0]) == scalar


# ---------------------------------------------------------------- the exact faces


@pytest.mark.parametrize("face", range(6))
def test_a_point_exactly_on_any_face_is_inside(face):
    box = Box((-0.1, -0.2, 0.0), (0.1, 0.2, 0.3))
    p = [0.0, 0.0, 0.15]
    axis, upper = divmod(face, 2)
    p[axis] = (box.hi if upper else box.lo)[axis]
    point = (p[0], p[1], p[2])
    assert box.contains(point)
    region = WorkRegion((box,))
    assert region.point_violation(point) is None
    assert region.segment_violation(point, (0.0, 0.0, 0.15)) is None
    assert region.segment_violation((0.0, 0.0, 0.15), point) is None
    assert region.pose_safe(point, point, point)
    assert _two_box(region).pose_violation(point, point, point) is None
    just_out = list(p)
    just_out[axis] = math.nextafter(p[axis], math.inf if upper else -math.inf)
    outside = (just_out[0], just_out[1], just_out[2])
    assert not box.contains(outside)
    assert not region.pose_safe(outside, point, point)
    assert not region.pose_safe(point, point, outside)
    # a keep-out box counts its faces too: touching it is a violation
    fenced = WorkRegion((Box((-1, -1, -1), (1, 1, 1)),), (box,))
    assert fenced.point_violation(point) is not None
    assert fenced.segment_violation(point, (0.5, 0.5, 0.5)) is not None


def test_every_pose_of_the_arm_with_its_points_on_the_faces_is_safe_everywhere():
    """The box is exactly the bounding box of the pose: every point lies in it, some on faces.
    The poses are on whole servo ticks, so the way from one to itself does not move."""
    for q_any in [(0.3, math.radians(70), math.radians(-80)), (-1.0, 0.4, 0.9), PARK_Q]:
        q = servo_goal(ARM, q_any)
        pts = _points(q)
        region = WorkRegion((_bounding_box(list(pts), [0.0] * 6),))
        assert region.pose_safe(*pts)
        assert region.pose_violation(*pts) is None
        assert path_violation(ARM, region, q, q) is None
        assert bool(region.pose_safe_batch(forward_batch(ARM, np.array([q])))[0])


PARK_Q = ARM.park_rad


# ---------------------------------------------------------------- path_violation


@st.composite
def path_and_box(draw: st.DrawFn) -> tuple[Vec3, Vec3, Box]:
    """A joint-space line and a box around some of the arm's points along it."""
    a = draw(joint_angles_within_limits())
    if draw(st.booleans()):
        b = draw(joint_angles_within_limits())
    else:  # short moves, as a hold sends them
        step = st.floats(-0.3, 0.3)
        b = (a[0] + draw(step), a[1] + draw(step), a[2] + draw(step))
    chosen = draw(st.lists(st.sampled_from(range(3)), min_size=1, max_size=3, unique=True))
    fracs = draw(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=4))
    pts: list[Vec3] = []
    for s in [0.0, 1.0, *fracs]:
        q = tuple(x + s * (y - x) for x, y in zip(a, b, strict=True))
        along = _points(q)  # type: ignore[arg-type]
        pts.extend(along[i] for i in chosen)
    return a, b, _bounding_box(pts, draw(st.lists(margin, min_size=6, max_size=6)))


def _sampled(region: WorkRegion, a: Vec3, b: Vec3, include_start: bool) -> str | None:
    """The general check, sampled four times finer than the checks under test: the oracle."""
    several = _two_box(region)
    return path_violation(ARM, several, a, b, MAX_STEP_M / 4, include_start=include_start)


@settings(max_examples=300, deadline=None)
@given(path_and_box(), st.booleans())
def test_the_one_box_path_check_agrees_with_the_general_one(case, include_start):
    a, b, box = case
    one = WorkRegion((box,))
    fast = path_violation(ARM, one, a, b, include_start=include_start)
    general = path_violation(ARM, _two_box(one), a, b, include_start=include_start)
    # Both sample the way: they may differ only where it passes within a step of a face.
    if _sampled(WorkRegion((_grown(box, MAX_STEP_M),)), a, b, include_start) is not None:
        assert fast is not None  # a point gets more than a step out: both must see it
        assert general is not None
    if _shrinkable(box):
        inner = WorkRegion((_grown(box, -MAX_STEP_M),))
        if fast is not None or general is not None:  # no refusal of a way well inside
            assert _sampled(inner, a, b, include_start) is not None


def _shrinkable(box: Box) -> bool:
    return all(h - lo > 2 * MAX_STEP_M + 1e-6 for lo, h in zip(box.lo, box.hi, strict=True))


# ---------------------------------------------------------------- choose_solution, feasible_batch


@st.composite
def target_and_region(draw: st.DrawFn) -> tuple[Vec3, WorkRegion]:
    q = draw(joint_angles_within_limits())
    target = _points(q)[2]
    allowed = tuple(draw(box_around(q, clear_margin)) for _ in range(draw(st.integers(1, 2))))
    keep_out: tuple[Box, ...] = ()
    if draw(st.integers(0, 3)) == 0:
        keep_out = (draw(box_around(draw(joint_angles_within_limits()), clear_margin)),)
    if draw(st.booleans()):
        allowed = default_region().allowed
    return target, WorkRegion(allowed, keep_out)


@settings(max_examples=200, deadline=None)
@given(target_and_region())
def test_every_candidate_verdict_agrees_with_the_general_region_check(case):
    target, region = case
    choice = choose_solution(ARM, region, target)
    for c in choice.candidates:
        if c.verdict is SolutionVerdict.JOINT_LIMIT:
            continue
        general = _general_pose_safe(region, c.q)
        assert (c.verdict is not SolutionVerdict.REGION) == general, (c, region)
    feasible = feasible_batch(ARM, region, np.array([target]))[0]
    q_batch, ok = inverse_batch(ARM, np.array([target]))
    for k in range(4):
        if not ok[0, k]:
            assert not feasible[k]
            continue
        q = tuple(float(v) for v in q_batch[0, k])
        in_limits = all(lo <= v <= hi for v, (lo, hi) in zip(q, ARM.limits, strict=True))
        assert bool(feasible[k]) == (in_limits and _general_pose_safe(region, q))  # type: ignore[arg-type]
    chosen = choice.solution
    if chosen is not None:
        assert _general_pose_safe(region, chosen.q)
