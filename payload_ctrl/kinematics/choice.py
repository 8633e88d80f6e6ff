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

from payload_ctrl.errors import InvalidInputError
from payload_ctrl.kinematics.arm import ArmModel
from payload_ctrl.kinematics.forward import forward
from payload_ctrl.kinematics.frames import LEVEL_GRAVITY
from payload_ctrl.kinematics.inverse import inverse
from payload_ctrl.kinematics.region import WorkRegion

Vec3 = tuple[float, float, float]

PHI_TIE_RAD = 1e-9
"""Corrected ground angles closer than this (rad) count as equal; travel time decides."""

_HALF_PI = math.pi / 2
_DEG = 180.0 / math.pi


class Verdict(Enum):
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
    the last pose; ``ee_m`` end-effector (m, base frame).
    """

    q: Vec3
    branch: str
    verdict: Verdict
    reason: str
    phi_rad: float
    phi_c_rad: float
    travel_s: float
    ee_m: Vec3

    @property
    def valid(self) -> bool:
        """True when the candidate passed limits and region (chosen or merely worse)."""
        return self.verdict in _VALID


_VALID = frozenset({Verdict.CHOSEN, Verdict.WORSE_PHI, Verdict.LONGER_TRAVEL})


class Choice(NamedTuple):
    """The outcome for one target: every candidate, the chosen index (or None) and why."""

    target_m: Vec3
    candidates: tuple[Candidate, ...]
    chosen: int | None
    reason: str

    @property
    def solution(self) -> Candidate | None:
        """The chosen candidate, or None when the request is refused."""
        return None if self.chosen is None else self.candidates[self.chosen]

    @property
    def verdict(self) -> Verdict:
        """CHOSEN, or the refusal of the best-placed candidate (OUT_OF_REACH when none)."""
        if self.chosen is not None:
            return Verdict.CHOSEN
        if not self.candidates:
            return Verdict.OUT_OF_REACH
        if any(c.verdict is Verdict.REGION for c in self.candidates):
            return Verdict.REGION
        return Verdict.JOINT_LIMIT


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
    require_finite("last pose", q0)
    gx, gy, gz = gravity
    g_norm = gx * gx + gy * gy + gz * gz
    if not abs(g_norm - 1.0) < 1e-6:  # also refuses NaN
        raise InvalidInputError(f"gravity must be a unit vector, got {gravity!r}")

    solutions = inverse(arm, x, y, z, q0[0])
    if not solutions:
        reach = math.hypot(math.hypot(x, y) - arm.a1, z - arm.d1)
        return Choice(
            target_m,
            (),
            None,
            f"out of reach: {reach:.3f} m from joint 2, links reach"
            f" {abs(arm.a2 - arm.a3):.3f}..{arm.a2 + arm.a3:.3f} m",
        )

    limits = arm.limits
    candidates: list[Candidate] = []
    best = -1
    best_phi = math.inf
    best_time = math.inf
    for sol in solutions:
        q = sol.q
        t1, t2, t3 = q
        pose = forward(arm, q)
        ee = pose.end_effector
        phi = _HALF_PI - t2 - t3
        c23 = math.cos(t2 + t3)
        dot = math.cos(t1) * c23 * gx + math.sin(t1) * c23 * gy + math.sin(t2 + t3) * gz
        phi_c = math.acos(1.0 if dot > 1.0 else -1.0 if dot < -1.0 else dot)
        travel = arm.travel_time_s(q0, q)
        verdict = Verdict.CHOSEN
        reason = ""
        for i in range(3):
            lo, hi = limits[i]
            if not lo <= q[i] <= hi:
                verdict = Verdict.JOINT_LIMIT
                reason = (
                    f"joint {i + 1} at {q[i] * _DEG:.2f} deg outside"
                    f" [{lo * _DEG:.1f}, {hi * _DEG:.1f}]"
                )
                break
        else:
            why = region.pose_violation(pose.joint2, pose.joint3, ee)
            if why is not None:
                verdict = Verdict.REGION
                reason = why
            elif phi_c < best_phi - phi_tie_rad or (
                phi_c <= best_phi + phi_tie_rad and travel < best_time
            ):
                best, best_phi, best_time = len(candidates), phi_c, travel
        candidates.append(Candidate(q, sol.label, verdict, reason, phi, phi_c, travel, ee))

    if best < 0:
        return Choice(
            target_m,
            tuple(candidates),
            None,
            "no valid solution: " + "; ".join(f"{c.branch} {c.reason}" for c in candidates),
        )
    for i, c in enumerate(candidates):
        if c.verdict is not Verdict.CHOSEN:
            continue
        if i == best:
            candidates[i] = c._replace(reason=f"smallest phi_c {c.phi_c_rad * _DEG:.2f} deg")
        elif c.phi_c_rad > best_phi + phi_tie_rad:
            candidates[i] = c._replace(
                verdict=Verdict.WORSE_PHI,
                reason=f"phi_c {c.phi_c_rad * _DEG:.2f} deg > {best_phi * _DEG:.2f} deg",
            )
        else:
            candidates[i] = c._replace(
                verdict=Verdict.LONGER_TRAVEL,
                reason=f"travel {c.travel_s:.3f} s >= {best_time:.3f} s at equal phi_c",
            )
    return Choice(target_m, tuple(candidates), best, "chosen " + candidates[best].branch)
