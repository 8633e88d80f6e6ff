"""Whether a move to an arm-frame target is taken, and how: the one decision for the controller
and for ``payload-ctrl solve``.

The checks, in order: the vehicle's tilt, the solution choice (reach, travel limits, work region,
ground angle, travel; ``kinematics.choice``) and the way there (``kinematics.path``: direct when
the joint-space line is safe, else home a joint at a time and on from the parking pose). Pure
functions: no state, no I/O.
"""

from __future__ import annotations

import itertools
import math
from enum import Enum
from typing import NamedTuple

from payload_ctrl.core.events import Refusal
from payload_ctrl.errors import InvalidInputError
from payload_ctrl.kinematics import ArmModel, Choice, SolutionVerdict, WorkRegion, choose_solution
from payload_ctrl.kinematics.path import path_violation, way_violation
from payload_ctrl.kinematics.starts import WayStarts
from payload_ctrl.vectors import Vec3


class Check(Enum):
    """Which check decided a move."""

    NONE = "none"
    """Every check passed."""
    TILT = "tilt"
    REACH = "reach"
    JOINT_LIMIT = "joint limit"
    WORK_REGION = "work region"
    PATH = "path"


_REFUSAL_OF_VERDICT = {
    SolutionVerdict.OUT_OF_REACH: (Refusal.OUT_OF_REACH, Check.REACH),
    SolutionVerdict.JOINT_LIMIT: (Refusal.JOINT_LIMIT, Check.JOINT_LIMIT),
    SolutionVerdict.REGION: (Refusal.WORK_REGION, Check.WORK_REGION),
}


class MoveDecision(NamedTuple):
    """A move's outcome: the choice, the waypoints (empty when refused) and why not.

    ``refusal`` is ``Refusal.NONE`` and ``check`` is ``Check.NONE`` when the move is taken;
    otherwise they say which check refused it and ``reason`` says why, for people.
    """

    choice: Choice | None
    """None when a check before the choice (the tilt) refused the move."""
    waypoints: tuple[Vec3, ...]
    refusal: Refusal
    check: Check
    reason: str

    @property
    def accepted(self) -> bool:
        """Whether the move is taken."""
        return self.refusal is Refusal.NONE


def tilt_refusal(tilt_rad: float, limit_rad: float) -> str | None:
    """Why a vehicle tilted ``tilt_rad`` may not start a motion (limit ``limit_rad``), or None."""
    if tilt_rad > limit_rad:
        return f"vehicle tilt {math.degrees(tilt_rad):.1f} deg > {math.degrees(limit_rad):.1f} deg"
    return None


def choice_refusal(choice: Choice) -> tuple[Refusal, Check] | None:
    """The refusal and check of a choice that has no solution, or None when one is chosen."""
    if choice.chosen is not None:
        return None
    return _REFUSAL_OF_VERDICT[choice.verdict]


DETOUR_CLEARANCE_M = 0.0035
"""How far (m) inside every face a way home a joint at a time must keep: the horn hangs off the
servos' way by its compliance band under gravity (docs/controller.md "The work region on the
servos' way": up to 3.2 mm at full reach), and a detour is taken only where that cannot bring
it out; the straight way keeps the region's own faces, as every other way does."""


def way_home(arm: ArmModel, region: WorkRegion, starts: WayStarts) -> tuple[Vec3, ...] | str:
    """Waypoints from where the arm was measured (the way's first leg checked from wherever its
    servos may be, ``path.way_violation``) to the parking pose (rad): the direct line when it
    is safe, else the joints brought home one at a time, in the order of least travel time whose
    every leg keeps ``DETOUR_CLEARANCE_M`` inside the region (a pose beside a face whose
    straight way home crosses it); a string saying why there is no safe way otherwise."""
    park = arm.park_rad
    start = starts.measured
    direct = way_violation(arm, region, starts, park)
    if direct is None:
        return (park,)
    try:
        clear = region.inset(DETOUR_CLEARANCE_M)
    except InvalidInputError:
        return f"no safe way home: {direct}"
    ways: list[tuple[Vec3, ...]] = []
    for order in itertools.permutations(range(3)):
        q, way = list(start), list[Vec3]()
        for joint in order:
            if q[joint] != park[joint]:
                q[joint] = park[joint]
                way.append((q[0], q[1], q[2]))
        if way:  # none when the arm was measured parked (its way home from where it may be)
            ways.append(tuple(way))
    ways.sort(key=lambda w: _travel_s(arm, start, w))
    for home in ways:
        legs = itertools.pairwise(home)
        # the start is where the arm is (it may stand within the clearance of a face)
        if way_violation(arm, clear, starts, home[0], include_start=False) is None and all(
            path_violation(arm, clear, a, b) is None for a, b in legs
        ):
            return home
    return f"no safe way home: {direct}"


def _travel_s(arm: ArmModel, start: Vec3, way: tuple[Vec3, ...]) -> float:
    """The time (s) the arm takes through ``way`` from ``start``, leg by leg."""
    return sum(arm.travel_time_s(a, b) for a, b in zip((start, *way[:-1]), way, strict=True))


def plan_way(
    arm: ArmModel, region: WorkRegion, starts: WayStarts, goal: Vec3
) -> tuple[Vec3, ...] | str:
    """Waypoints from where the arm was measured to ``goal`` (rad), the first leg checked from
    wherever its servos may be (``path.way_violation``): direct when that line is safe, else
    home (``way_home``) and on from the parking pose; a string saying why there is no safe way
    otherwise."""
    direct = way_violation(arm, region, starts, goal)
    if direct is None:
        return (goal,)
    home = way_home(arm, region, starts)
    if not isinstance(home, str) and path_violation(arm, region, arm.park_rad, goal) is None:
        return (*home, goal)
    return f"no safe way to the target: {direct}"


def decide_move(
    arm: ArmModel,
    region: WorkRegion,
    target_arm: Vec3,
    gravity: Vec3,
    last_goal: Vec3,
    starts: WayStarts,
    phi_tie_rad: float,
) -> MoveDecision:
    """Choose a solution for ``target_arm`` (m, arm base frame) and plan the way to it.

    ``last_goal`` is the pose (rad) last sent (travel is counted from it); ``starts`` say where
    the way may begin (``BoardSession.way_starts``). ``gravity`` is the unit gravity in the arm
    frame.

    Raises
    ------
    InvalidInputError
        A non-finite target or pose, or a gravity that is not a unit vector.
    """
    choice = choose_solution(arm, region, target_arm, last_goal, gravity, phi_tie_rad)
    refused = choice_refusal(choice)
    if refused is not None:
        return MoveDecision(choice, (), refused[0], refused[1], choice.reason)
    goal = choice.candidates[choice.chosen or 0].q
    way = plan_way(arm, region, starts, goal)
    if isinstance(way, str):
        return MoveDecision(choice, (), Refusal.WORK_REGION, Check.PATH, way)
    return MoveDecision(choice, way, Refusal.NONE, Check.NONE, "")
