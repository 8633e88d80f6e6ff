"""The work region (thesis Fig. 2.5): body-fixed boxes the arm must stay in and boxes it must avoid.

The thesis's region is "a safe space", not a reach: legs and propellers move with the body, so the
boxes are fixed in the arm base frame. A pose is safe when the end-effector, the joint-3 centre and
the whole link segments joint 2 -> joint 3 -> end-effector lie inside the union of the allowed boxes
and touch no keep-out box. Boundaries count as inside an allowed box and as touching a keep-out box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from payload_ctrl.errors import InvalidInputError
from payload_ctrl.vectors import Vec3

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class Box:
    """Axis-aligned box in the arm base frame (m): ``lo`` <= p <= ``hi`` on each axis."""

    lo: Vec3
    hi: Vec3
    name: str = ""

    def __post_init__(self) -> None:
        for lo, hi in zip(self.lo, self.hi, strict=True):
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise InvalidInputError(
                    f"box {self.name!r}: bounds {self.lo}..{self.hi} are not a box"
                )

    def contains(self, p: Vec3) -> bool:
        """True when ``p`` (m) lies in the box, boundary included."""
        lo, hi = self.lo, self.hi
        return lo[0] <= p[0] <= hi[0] and lo[1] <= p[1] <= hi[1] and lo[2] <= p[2] <= hi[2]

    def clip_segment(self, p0: Vec3, p1: Vec3) -> tuple[float, float] | None:
        """Parameter interval [t0, t1] within [0, 1] of the segment p0 + t (p1 - p0) inside the box.

        None when the segment misses the box (slab method).
        """
        t0, t1 = 0.0, 1.0
        for axis in range(3):
            a, b = p0[axis], p1[axis]
            lo, hi = self.lo[axis], self.hi[axis]
            d = b - a
            if d == 0.0:
                if a < lo or a > hi:
                    return None
                continue
            ta, tb = (lo - a) / d, (hi - a) / d
            if ta > tb:
                ta, tb = tb, ta
            t0 = max(t0, ta)
            t1 = min(t1, tb)
            if t0 > t1:
                return None
        return t0, t1


@dataclass(frozen=True, slots=True)
class WorkRegion:
    """Union of ``allowed`` boxes minus the ``keep_out`` boxes, fixed to the vehicle body."""

    allowed: tuple[Box, ...]
    keep_out: tuple[Box, ...] = ()
    _one_box: tuple[float, float, float, float, float, float] | None = field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        if not self.allowed:
            raise InvalidInputError("a work region needs at least one allowed box")
        one = None
        if len(self.allowed) == 1 and not self.keep_out:
            (x0, y0, z0), (x1, y1, z1) = self.allowed[0].lo, self.allowed[0].hi
            one = (x0, y0, z0, x1, y1, z1)
        object.__setattr__(self, "_one_box", one)

    def inset(self, by_m: float) -> WorkRegion:
        """This region with every face moved ``by_m`` (m) inward: allowed boxes shrunk,
        keep-out boxes grown (negative: outward).

        Raises
        ------
        InvalidInputError
            An allowed box that the inset leaves empty.
        """

        def grown(box: Box, d: float) -> Box:
            lo = (box.lo[0] - d, box.lo[1] - d, box.lo[2] - d)
            return Box(lo, (box.hi[0] + d, box.hi[1] + d, box.hi[2] + d), box.name)

        return WorkRegion(
            tuple(grown(b, -by_m) for b in self.allowed),
            tuple(grown(b, by_m) for b in self.keep_out),
        )

    @property
    def single_box_bounds(self) -> tuple[float, float, float, float, float, float] | None:
        """``(x0, y0, z0, x1, y1, z1)`` (m) when the region is one allowed box, no keep-out."""
        return self._one_box

    def pose_safe(self, joint2: Vec3, joint3: Vec3, ee: Vec3) -> bool:
        """``pose_violation(...) is None``, fast for the common single-box region (hot path)."""
        one = self._one_box
        if one is None:
            return self.pose_violation(joint2, joint3, ee) is None
        x0, y0, z0, x1, y1, z1 = one
        # One convex box: both links are inside exactly when their three end points are.
        return (
            x0 <= ee[0] <= x1
            and y0 <= ee[1] <= y1
            and z0 <= ee[2] <= z1
            and x0 <= joint3[0] <= x1
            and y0 <= joint3[1] <= y1
            and z0 <= joint3[2] <= z1
            and x0 <= joint2[0] <= x1
            and y0 <= joint2[1] <= y1
            and z0 <= joint2[2] <= z1
        )

    def point_violation(self, p: Vec3) -> str | None:
        """None when ``p`` (m) is safe, else the reason as a phrase."""
        if not any(box.contains(p) for box in self.allowed):
            return "outside the allowed region"
        for box in self.keep_out:
            if box.contains(p):
                return f"inside keep-out box {box.name!r}"
        return None

    def segment_violation(self, p0: Vec3, p1: Vec3) -> str | None:
        """None when the whole segment p0-p1 is safe, else why not."""
        if len(self.allowed) == 1:
            # A box is convex: the segment is inside exactly when both ends are.
            box = self.allowed[0]
            if not (box.contains(p0) and box.contains(p1)):
                return "leaves the allowed region"
        elif not _covered(self.allowed, p0, p1):
            return "leaves the allowed region"
        for box in self.keep_out:
            if box.clip_segment(p0, p1) is not None:
                return f"enters keep-out box {box.name!r}"
        return None

    def pose_violation(self, joint2: Vec3, joint3: Vec3, ee: Vec3) -> str | None:
        """None when an arm pose is safe, else which point or link is not and why."""
        why = self.point_violation(ee)
        if why:
            return f"end-effector {why}"
        why = self.point_violation(joint3)
        if why:
            return f"joint-3 centre {why}"
        why = self.segment_violation(joint2, joint3)
        if why:
            return f"link joint2-joint3 {why}"
        why = self.segment_violation(joint3, ee)
        if why:
            return f"link joint3-end-effector {why}"
        return None

    def pose_safe_batch(self, points: FloatArray) -> BoolArray:
        """Batch form of ``pose_violation(...) is None``.

        ``points`` has shape (..., 3, 3): joint 2, joint 3 and end-effector (m) on axis -2.
        Returns shape (...) bool.
        """
        j2, j3, ee = points[..., 0, :], points[..., 1, :], points[..., 2, :]
        safe = self._segment_safe_batch(j2, j3) & self._segment_safe_batch(j3, ee)
        return safe

    def _segment_safe_batch(self, p0: FloatArray, p1: FloatArray) -> BoolArray:
        lo_t = []
        hi_t = []
        for box in self.allowed:
            t0, t1 = _clip_batch(box, p0, p1)
            lo_t.append(t0)
            hi_t.append(t1)
        if len(self.allowed) == 1:
            inside = (lo_t[0] <= 0.0) & (hi_t[0] >= 1.0)
        else:
            inside = _covered_batch(np.stack(lo_t, axis=-1), np.stack(hi_t, axis=-1))
        for box in self.keep_out:
            t0, t1 = _clip_batch(box, p0, p1)
            inside &= t0 > t1
        return inside


def _covered(boxes: tuple[Box, ...], p0: Vec3, p1: Vec3) -> bool:
    """True when the union of the boxes covers the whole segment p0-p1."""
    intervals = sorted(iv for box in boxes if (iv := box.clip_segment(p0, p1)) is not None)
    reach = 0.0
    for t0, t1 in intervals:
        if t0 > reach:
            return False
        reach = max(reach, t1)
        if reach >= 1.0:
            return True
    return False


def _clip_batch(box: Box, p0: FloatArray, p1: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Slab intervals of many segments; empty where t0 > t1. Shapes (...,)."""
    t0 = np.zeros(p0.shape[:-1])
    t1 = np.ones(p0.shape[:-1])
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for axis in range(3):
            a, b = p0[..., axis], p1[..., axis]
            lo, hi = box.lo[axis], box.hi[axis]
            d = b - a
            flat = d == 0.0
            ta = np.where(flat, -np.inf, (lo - a) / d)
            tb = np.where(flat, np.inf, (hi - a) / d)
            out_flat = flat & ((a < lo) | (a > hi))
            ta, tb = np.minimum(ta, tb), np.maximum(ta, tb)
            t0 = np.maximum(t0, ta)
            t1 = np.minimum(t1, np.where(out_flat, -np.inf, tb))
    return t0, t1


def _covered_batch(t0: FloatArray, t1: FloatArray) -> BoolArray:
    """Rows whose intervals (..., K) cover [0, 1]; empty intervals (t0 > t1) are ignored."""
    empty = t0 > t1
    t0 = np.where(empty, np.inf, t0)
    t1 = np.where(empty, -np.inf, t1)
    order = np.argsort(t0, axis=-1)
    t0s = np.take_along_axis(t0, order, axis=-1)
    t1s = np.take_along_axis(t1, order, axis=-1)
    reach = np.maximum.accumulate(t1s, axis=-1)
    prev = np.concatenate(
        [np.zeros((*t0.shape[:-1], 1)), np.maximum(reach[..., :-1], 0.0)], axis=-1
    )
    # Covered when no interval starts past the reach so far before the reach gets to 1.
    done_before = prev >= 1.0
    gap = (t0s > prev) & ~done_before
    covered: BoolArray = ~np.any(gap, axis=-1) & (reach[..., -1] >= 1.0)
    return covered


def default_region() -> WorkRegion:
    """SPEC default: x, y in [-0.155, 0.155] m, z in [0, 0.320] m (Fig. 2.5); no keep-out."""
    return WorkRegion(allowed=(Box((-0.155, -0.155, 0.0), (0.155, 0.155, 0.320), "safe-box"),))
