"""Where an intercept aims: at the moment the constant-velocity path says the arm meets the
target, the point the track's model set predicts, which averages a still object's fixes instead
of following each one (the arm then chased the vision noise: calm-air grabs came on 5-12 mm off)."""

from __future__ import annotations

import math
import random
import statistics

from payload_ctrl.core.events import TargetFrame, TargetUpdate
from payload_ctrl.kinematics import default_arm, forward
from tests.core.helpers import GCS, Run, status

TARGET = (0.10, 0.05, 0.24)
"""A still object in the level frame (m), well inside the arm's reach."""
NOISE_M = 0.008
"""The vision fixes' noise (m per axis, Gaussian, seeded)."""


def test_the_goals_on_a_still_object_spread_less_than_its_fixes():
    run = Run().booted()
    run.level_flight()
    rng = random.Random(3)
    for i in range(500):  # 5 s at 100 Hz: attitude each step, vision and board at 20 Hz
        if i % 5 == 0:
            x, y, z = TARGET
            n = NOISE_M
            fix = (x + rng.gauss(0.0, n), y + rng.gauss(0.0, n), z + rng.gauss(0.0, n))
            run.send(TargetUpdate(GCS, TargetFrame.LEVEL, fix, run.now - 90.0))
            if run.commands():
                run.send(status(run.commands()[-1].joints_rad))
        run.attitude()
    arm = default_arm()
    commands = run.commands()
    assert len(commands) > 40, "the intercept re-solved and sent its goals"
    goals = [forward(arm, c.joints_rad).end_effector for c in commands[len(commands) // 2 :]]
    spread = math.sqrt(sum(statistics.pvariance([g[a] for g in goals]) for a in range(3)))
    # the fixes spread NOISE_M * sqrt(3) (13.9 mm); aimed at the constant-velocity prediction
    # the goals spread 13.3 mm, at the model set's 6.5 mm
    assert spread < 0.6 * NOISE_M * math.sqrt(3), f"goals spread {spread * 1e3:.1f} mm"
    centre = [statistics.fmean(g[a] for g in goals) for a in range(3)]
    assert math.dist(centre, TARGET) < 0.003, "and centre on the object"
