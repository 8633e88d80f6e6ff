"""Choosing one IK solution (thesis 3.3.5, with SPEC's decisions).

Rules, in order:
1. travel limits: each joint inside its effective limits (thesis limits intersected with the
   servo's range under the calibration);
2. work region: end-effector, joint-3 centre and both links inside the body-fixed region;
3. ground angle: the smallest corrected ground angle ``phi_c = acos(u . g)`` between the last link
   ``u`` and gravity ``g`` (in level flight ``|phi_c| = |pi/2 - t2 - t3|``, eq. 3.26);
4. equal ``phi_c`` (within ``phi_tie_rad``): the least travel time from the last pose, each joint
   at its own speed limit;
5. nothing valid: no choice; the caller keeps the last pose.
Every candidate carries its verdict and a reason a person can read.
"""

from __future__ import annotations

import math
from enum import Enum
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from payload_ctrl.errors import InvalidInputError
from payload_ctrl.kinematics.arm import ArmModel
from payload_ctrl.kinematics.forward import forward_batch
from payload_ctrl.kinematics.frames import LEVEL_GRAVITY
from payload_ctrl.kinematics.inverse import inverse_batch, solve_raw
from payload_ctrl.kinematics.region import WorkRegion
from payload_ctrl.vectors import Vec3

PHI_TIE_RAD = 1e-9
"""Corrected ground angles closer than this (rad) count as equal; travel time decides."""

_HALF_PI = math.pi / 2
_DEG = 180.0 / math.pi


class SolutionVerdict(Enum):
    """What happened to a candidate solution (or to the whole request)."""

    CHOSEN = "chosen"
    OUT_OF_REACH = "out of reach"
    JOINT_LIMIT = "joint limit"
    REGION = "work region"
    WORSE_PHI = "worse phi"
    LONGER_TRAVEL = "longer travel"


class Candidate(NamedTuple):
    """One IK solution and what the choice made of it.

    ``q`` joint angles (rad); ``phi_rad`` ground angle of eq. 3.26 (signed, level flight);
    ``phi_c_rad`` corrected ground angle from gravity (unsigned, [0, pi]); ``travel_s`` time from
    the last pose; ``ee_m`` end-effector (m, base frame). ``detail`` holds the reason's format and
    values; ``reason`` renders it (formatting is left off the hot path).
    """

    q: Vec3
    branch: str
    verdict: SolutionVerdict
    phi_rad: float
    phi_c_rad: float
    travel_s: float
    ee_m: Vec3
    detail: tuple[str, tuple[object, ...]]

    @property
    def reason(self) -> str:
        """Why the candidate got its verdict, for people."""
        fmt, values = self.detail
        return fmt.format(*values)

    @property
    def valid(self) -> bool:
        """True when the candidate passed limits and region (chosen or merely worse)."""
        return self.verdict in _VALID


_VALID = frozenset(
    {SolutionVerdict.CHOSEN, SolutionVerdict.WORSE_PHI, SolutionVerdict.LONGER_TRAVEL}
)
_LIMIT_FMT = "joint {0} at {1:.2f} deg outside [{2:.1f}, {3:.1f}]"
_CHOSEN_FMT = "smallest phi_c {0:.2f} deg"
_WORSE_FMT = "phi_c {0:.2f} deg > {1:.2f} deg"
_LONGER_FMT = "travel {0:.3f} s >= {1:.3f} s at equal phi_c"
_NO_DETAIL: tuple[str, tuple[object, ...]] = ("", ())
_new = tuple.__new__
"""``tuple.__new__(Candidate, fields)`` builds a NamedTuple in C: the hot path builds four."""


class Choice(NamedTuple):
    """The outcome for one target: every candidate, the chosen index (or None) and why."""

    target_m: Vec3
    candidates: tuple[Candidate, ...]
    chosen: int | None
    out_of_reach: str = ""

    @property
    def solution(self) -> Candidate | None:
        """The chosen candidate, or None when the request is refused."""
        return None if self.chosen is None else self.candidates[self.chosen]

    @property
    def verdict(self) -> SolutionVerdict:
        """CHOSEN, or the refusal of the request (OUT_OF_REACH when IK has no solution)."""
        if self.chosen is not None:
            return SolutionVerdict.CHOSEN
        if not self.candidates:
            return SolutionVerdict.OUT_OF_REACH
        if any(c.verdict is SolutionVerdict.REGION for c in self.candidates):
            return SolutionVerdict.REGION
        return SolutionVerdict.JOINT_LIMIT

    @property
    def reason(self) -> str:
        """One line: which candidate was chosen, or why none was."""
        if self.chosen is not None:
            return "chosen " + self.candidates[self.chosen].branch
        if not self.candidates:
            return self.out_of_reach
        return "no valid solution: " + "; ".join(f"{c.branch} {c.reason}" for c in self.candidates)


def require_finite(name: str, values: tuple[float, ...]) -> None:
    """Raise InvalidInputError unless every value is a finite float."""
    for v in values:
        if not math.isfinite(v):
            raise InvalidInputError(f"{name} must be finite numbers, got {values!r}")


def choose_solution(
    arm: ArmModel,
    region: WorkRegion,
    target_m: Vec3,
    last_q: Vec3 | None = None,
    gravity: Vec3 = LEVEL_GRAVITY,
    phi_tie_rad: float = PHI_TIE_RAD,
) -> Choice:
    """Solve and choose for a magnet target (m, arm base frame).

    Parameters
    ----------
    last_q:
        Pose (rad) the arm is at or was last sent to; defaults to the parking pose.
    gravity:
        Unit gravity in the arm base frame (``frames.gravity_in_arm``); level flight by default.

    Raises
    ------
    InvalidInputError
        A non-finite target, pose or gravity, or a gravity that is not a unit vector.
    """
    x, y, z = target_m
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise InvalidInputError(f"target must be finite numbers (m), got {target_m!r}")
    q0 = arm.park_rad if last_q is None else last_q
    p1, p2, p3 = q0
    if not (math.isfinite(p1) and math.isfinite(p2) and math.isfinite(p3)):
        raise InvalidInputError(f"last pose must be finite numbers (rad), got {q0!r}")
    gx, gy, gz = gravity
    if not abs(gx * gx + gy * gy + gz * gz - 1.0) < 1e-6:  # also refuses NaN
        raise InvalidInputError(f"gravity must be a unit vector, got {gravity!r}")

    solutions = solve_raw(arm, x, y, z, p1)
    if not solutions:
        reach = math.hypot(math.hypot(x, y) - arm.a1, z - arm.d1)
        return Choice(
            target_m,
            (),
            None,
            f"out of reach: {reach:.3f} m from joint 2, links reach"
            f" {abs(arm.a2 - arm.a3):.3f}..{arm.a2 + arm.a3:.3f} m",
        )

    (lo1, hi1), (lo2, hi2), (lo3, hi3) = arm.limits
    w1, w2, w3 = arm.inverse_speeds_s_rad
    a1, d1, a2, a3 = arm.lengths_m
    cos, sin, acos = math.cos, math.sin, math.acos
    chosen, joint_limit, in_region = (
        SolutionVerdict.CHOSEN,
        SolutionVerdict.JOINT_LIMIT,
        SolutionVerdict.REGION,
    )
    # One pass builds every candidate; only the valid ones are rebuilt once the best is known.
    candidates: list[Candidate] = []
    best = -1
    best_phi = math.inf
    best_time = math.inf
    last_t1 = math.nan
    c1 = s1 = 0.0
    for t1, t2, t3, label in solutions:
        if t1 != last_t1:  # two solutions share each branch's t1
            last_t1, c1, s1 = t1, cos(t1), sin(t1)
        c23, s23 = cos(t2 + t3), sin(t2 + t3)
        dot = c1 * c23 * gx + s1 * c23 * gy + s23 * gz
        phi_c = acos(1.0 if dot > 1.0 else -1.0 if dot < -1.0 else dot)
        travel = max(abs(t1 - p1) * w1, abs(t2 - p2) * w2, abs(t3 - p3) * w3)
        q = (t1, t2, t3)
        phi = _HALF_PI - t2 - t3
        if not lo1 <= t1 <= hi1:
            values: tuple[object, ...] = (1, t1 * _DEG, lo1 * _DEG, hi1 * _DEG)
        elif not lo2 <= t2 <= hi2:
            values = (2, t2 * _DEG, lo2 * _DEG, hi2 * _DEG)
        elif not lo3 <= t3 <= hi3:
            values = (3, t3 * _DEG, lo3 * _DEG, hi3 * _DEG)
        else:
            # Forward kinematics inline (the formulas of forward.forward, eq. 3.10 and 3.14).
            r3 = a1 + a2 * cos(t2)
            z3 = d1 + a2 * sin(t2)
            r = r3 + a3 * c23
            ee = (r * c1, r * s1, z3 + a3 * s23)
            j2 = (a1 * c1, a1 * s1, d1)
            j3 = (r3 * c1, r3 * s1, z3)
            if not region.pose_safe(j2, j3, ee):
                why = region.pose_violation(j2, j3, ee)
                candidates.append(
                    _new(Candidate, (q, label, in_region, phi, phi_c, travel, ee, ("{0}", (why,))))
                )
                continue
            if phi_c < best_phi - phi_tie_rad or (
                phi_c <= best_phi + phi_tie_rad and travel < best_time
            ):
                best, best_phi, best_time = len(candidates), phi_c, travel
            candidates.append(
                _new(Candidate, (q, label, chosen, phi, phi_c, travel, ee, _NO_DETAIL))
            )
            continue
        # Refused by a travel limit: IK is exact, so the magnet would be at the target itself.
        candidates.append(
            _new(
                Candidate,
                (q, label, joint_limit, phi, phi_c, travel, target_m, (_LIMIT_FMT, values)),
            )
        )
    for i, c in enumerate(candidates):
        if c.verdict is not chosen:
            continue
        q, label, _, phi, phi_c, travel, ee, _ = c
        detail: tuple[str, tuple[object, ...]]
        if i == best:
            verdict, detail = chosen, (_CHOSEN_FMT, (phi_c * _DEG,))
        elif phi_c > best_phi + phi_tie_rad:
            verdict, detail = (
                SolutionVerdict.WORSE_PHI,
                (_WORSE_FMT, (phi_c * _DEG, best_phi * _DEG)),
            )
        else:
            verdict, detail = SolutionVerdict.LONGER_TRAVEL, (_LONGER_FMT, (travel, best_time))
        candidates[i] = _new(Candidate, (q, label, verdict, phi, phi_c, travel, ee, detail))
    return _new(Choice, (target_m, tuple(candidates), best if best >= 0 else None, ""))


def feasible_batch(
    arm: ArmModel, region: WorkRegion, points: npt.NDArray[np.float64], t1_hint: float = 0.0
) -> npt.NDArray[np.bool_]:
    """Which IK solutions of many targets pass the travel limits and the work region.

    ``points`` has shape (N, 3) (m, arm base frame); returns shape (N, 4) bool in the solution
    order of ``inverse_batch`` (A-, A+, B-, B+). Agrees with the Verdicts of ``choose_solution``.
    """
    q, ok = inverse_batch(arm, points, t1_hint)
    for i, (lo, hi) in enumerate(arm.limits):
        qi = q[..., i]
        ok &= (qi >= lo) & (qi <= hi)
    safe = region.pose_safe_batch(forward_batch(arm, np.where(ok[..., None], q, 0.0)))
    feasible: npt.NDArray[np.bool_] = ok & safe
    return feasible
