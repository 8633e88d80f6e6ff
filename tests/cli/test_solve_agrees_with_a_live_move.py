"""``payload-ctrl solve`` and a live MOVE decide alike: for random work regions, start poses and
targets, both accept (with the same waypoints) or both refuse (with the same refusal and reason).

The live side is the controller core, stepped as the process steps it: the board reports the
start pose, the vehicle reports a steady attitude (level for BODY_FRD moves, tilted up to 35 deg
for LEVEL ones), the move arrives.
"""

from __future__ import annotations

import math
import random

import pytest

from payload_ctrl.app.wiring import controller_settings
from payload_ctrl.config import Config, config_from_mapping
from payload_ctrl.core.controller import Controller
from payload_ctrl.core.decision import Check
from payload_ctrl.core.events import (
    BoardCommandOut,
    MoveRequest,
    Refusal,
    RequestState,
    RequestUpdate,
    TargetFrame,
)
from payload_ctrl.errors import ConfigError
from payload_ctrl.kinematics import Frame
from payload_ctrl.tools.solve import context_of, solve_one
from payload_ctrl.vectors import Vec3
from tests.core.helpers import GCS, Run, status

CASES = 1000


def random_config(rng: random.Random) -> Config:
    """A valid configuration with a random allowed box (some with a keep-out box)."""
    while True:
        lo = [rng.uniform(-0.2, -0.02), rng.uniform(-0.2, -0.02), rng.uniform(-0.05, 0.05)]
        hi = [rng.uniform(0.02, 0.2), rng.uniform(0.02, 0.2), rng.uniform(0.2, 0.33)]
        region: dict[str, object] = {"allowed": [{"name": "box", "lo": lo, "hi": hi}]}
        if rng.random() < 0.3:
            c = [rng.uniform(-0.15, 0.15), rng.uniform(-0.15, 0.15), rng.uniform(0.1, 0.3)]
            region["keep_out"] = [
                {
                    "name": "camera",
                    "lo": [c[0] - 0.02, c[1] - 0.02, c[2] - 0.02],
                    "hi": [c[0] + 0.02, c[1] + 0.02, c[2] + 0.02],
                }
            ]
        try:
            return config_from_mapping({"region": region})
        except ConfigError:
            continue  # the parked arm would not be safe in it: draw again


def random_pose(rng: random.Random, config: Config) -> Vec3:
    arm = config.to_arm_model()
    if rng.random() < 0.3:
        return arm.park_rad
    (lo1, hi1), (lo2, hi2), (lo3, hi3) = arm.limits
    return (rng.uniform(lo1, hi1), rng.uniform(lo2, hi2), rng.uniform(lo3, hi3))


def live_move(
    config: Config,
    start: Vec3,
    target: Vec3,
    level: bool = False,
    roll: float = 0.0,
    pitch: float = 0.0,
) -> tuple[Refusal, str, list[Vec3]]:
    """The controller's answer to a move (BODY_FRD, or LEVEL with the vehicle steady at ``roll``,
    ``pitch``, rad) with the arm at ``start``: the refusal (NONE when taken), its text, and the
    goals it sent."""
    run = Run(ctl=Controller(controller_settings(config))).booted(status(q=start))
    for _ in range(50):  # the attitude filter settles on a steady vehicle
        run.attitude(roll, pitch)
    frame = TargetFrame.LEVEL if level else TargetFrame.BODY_FRD
    out = run.send(MoveRequest(7, GCS, frame, target))
    update = next(o for o in out if isinstance(o, RequestUpdate) and o.request_id == 7)
    goals = [o.joints_rad for _, o in run.outputs if isinstance(o, BoardCommandOut)]
    if update.state is RequestState.IN_PROGRESS:
        return Refusal.NONE, "", goals
    return update.refusal, update.text, goals


def test_solve_and_a_live_move_agree_on_random_targets_and_regions() -> None:
    rng = random.Random(20261215)
    seen: set[Check] = set()
    config = random_config(rng)
    for case in range(CASES):
        if case % 4 == 3:
            config = random_config(rng)
        start = random_pose(rng, config)
        target = (rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.35))
        level = case % 2 == 1  # half in the level frame, the vehicle tilted up to 35 deg
        roll, pitch = (rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6)) if level else (0.0, 0.0)
        frame = Frame.LEVEL if level else Frame.BODY
        solved = solve_one(context_of(config), target, frame, roll, pitch, start)
        refusal, text, goals = live_move(config, start, target, level, roll, pitch)
        d = solved.decision
        where = f"case {case}: start {start}, {frame} {target} at {roll}, {pitch}: {config.region}"
        assert d.refusal is refusal, where
        assert d.reason == text, where
        if d.accepted:
            # the same goal (the live attitude estimate differs from the exact angles by ~1e-16)
            assert len(goals) == 1, where
            assert goals[0] == pytest.approx(d.waypoints[0], abs=1e-9), where
        else:
            assert goals == [], where
        seen.add(d.check)
    # the draw exercised every check
    assert seen == {
        Check.NONE,
        Check.TILT,
        Check.REACH,
        Check.JOINT_LIMIT,
        Check.WORK_REGION,
        Check.PATH,
    }


def test_the_shallow_region_case_solve_says_the_path_check_refuses() -> None:
    """A level-frame target the choice accepts but whose way is unsafe: solve refuses it with the
    reason the live move gives ("no safe way to the target: on the way at ...")."""
    rng = random.Random(5)
    for _ in range(2000):
        config = random_config(rng)
        start = random_pose(rng, config)
        target = (rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(0.1, 0.3))
        solved = solve_one(context_of(config), target, Frame.BODY, 0.0, 0.0, start)
        if solved.decision.check is Check.PATH:
            assert solved.decision.choice is not None
            assert solved.decision.choice.chosen is not None  # the choice alone would take it
            assert solved.decision.reason.startswith("no safe way to the target: on the way at")
            assert live_move(config, start, target)[1] == solved.decision.reason
            return
    raise AssertionError("no path refusal drawn")


def test_a_tilted_vehicle_is_refused_by_the_tilt_check() -> None:
    solved = solve_one(
        context_of(config_from_mapping({})),
        (0.1, 0.0, 0.25),
        Frame.LEVEL,
        math.radians(40),
        0.0,
        None,
    )
    assert solved.decision.check is Check.TILT
    assert solved.decision.refusal is Refusal.TILT_LIMIT
    assert solved.decision.reason == "vehicle tilt 40.0 deg > 30.0 deg"
