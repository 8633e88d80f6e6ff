"""A hold sliding along a face while the board's STATUS comes late (a loaded companion): every
goal replaces one the servos are still turning to, from a pose the core last saw tens of ms ago.
The servos here are ideal (no droop, no compliance): what they do is exactly their profile, so
any excursion is the core checking the way from the wrong start."""

import math

import numpy as np
import pytest

from payload_ctrl.board.convert import speed_units
from payload_ctrl.core.events import BoardCommandOut, BoardFlags, BoardStatus, MagnetState
from payload_ctrl.kinematics import default_arm, default_region, forward_batch
from tests.core.holding import holding
from tests.kinematics.servo_sim import RAD_S_PER_UNIT, goal_ticks_pose, outside_by

ARM = default_arm()
(BOX,) = default_region().allowed
STEP_S = 0.005
STATUS_EVERY = 10
"""A STATUS every 10 steps (50 ms, the board's 20 Hz)."""


class IdealServos:
    """Three servos, each turning at its Moving Speed straight to its goal tick (rad)."""

    def __init__(self, q) -> None:
        self.q = np.asarray(q, dtype=float)
        self.goal = self.q.copy()
        self.rate = np.ones(3)

    def take(self, cmd: BoardCommandOut) -> None:
        self.goal = np.asarray(goal_ticks_pose(ARM, cmd.joints_rad))
        self.rate = np.array([speed_units(v) for v in cmd.speeds_rad_s]) * RAD_S_PER_UNIT

    def run(self, dt: float, samples: int = 8) -> np.ndarray:
        """Advance ``dt`` (s); the arm's points (m) along the way, shape (samples, 3, 3)."""
        travel = self.goal - self.q
        t = np.linspace(0.0, dt, samples)[:, None]
        q = self.q + np.sign(travel) * np.minimum(self.rate * t, np.abs(travel))
        self.q = q[-1].copy()
        return forward_batch(ARM, q)

    def moving(self) -> tuple[bool, bool, bool]:
        m = np.abs(self.goal - self.q) > 1e-12
        return (bool(m[0]), bool(m[1]), bool(m[2]))


def measured(q: np.ndarray) -> tuple[float, float, float]:
    """Present Position: the nearest whole tick of each joint (rad)."""
    out = [j.tick_to_angle(round(j.angle_to_tick(a))) for j, a in zip(ARM.joints, q, strict=True)]
    return (out[0], out[1], out[2])


def worst_excursion_m(
    point, status_age_steps: int, pitch_deg: float, hz: float
) -> tuple[float, int]:
    """How far (m) the ideal servos' points get outside the box over 3 s of a hold of ``point``
    (LEVEL, m) on a pitch sway, with each STATUS ``status_age_steps`` steps old; and how many
    goals went out."""
    run = holding(point)
    run.board = None  # this test sends every STATUS itself
    servos = IdealServos(run.ctl.status(run.now).measured_q)
    history: list[tuple[np.ndarray, tuple[bool, bool, bool], int]] = []
    taken_seq = run.last_seq_out()
    seen = len(run.outputs)
    worst, sent = -math.inf, 0
    for k in range(round(3.0 / STEP_S)):
        pitch = math.radians(pitch_deg) * math.sin(2 * math.pi * hz * k * STEP_S)
        run.attitude(pitch=pitch, dt=STEP_S)
        for _, out in run.outputs[seen:]:
            if isinstance(out, BoardCommandOut):
                servos.take(out)  # it lands within the step
                taken_seq, sent = out.seq, sent + 1
        seen = len(run.outputs)
        worst = max(worst, outside_by(servos.run(STEP_S), BOX))
        history.append((servos.q.copy(), servos.moving(), taken_seq))
        if k % STATUS_EVERY == 0 and len(history) > status_age_steps:
            q, moving, seq = history[-1 - status_age_steps]
            report = BoardStatus(
                measured(q), moving, MagnetState.OFF, (0, 0, 0), seq, 1, BoardFlags.NONE
            )
            # a goal the STATUS set free goes out now and lands in the next step
            run.outputs.extend((run.now, o) for o in run.ctl.step(run.now, report))
    return worst, sent


CASES = [
    *(((0.154, 0.0, 0.2), 10.0, 1.0, age) for age in (0, 6, 12, 20)),
    ((0.0, 0.154, 0.2), 15.0, 0.5, 20),
]
"""Points 1 mm inside the +x and +y faces, swayed so the hold slides along them; a STATUS up to
100 ms old. Checked from the measured pose alone, each of these took the servos 0.04-0.28 mm
out."""


@pytest.mark.parametrize(("point", "pitch_deg", "hz", "age_steps"), CASES)
def test_a_hold_never_sends_a_way_that_takes_the_arm_out_from_where_the_servos_really_are(
    point, pitch_deg, hz, age_steps
):
    worst, sent = worst_excursion_m(point, age_steps, pitch_deg, hz)
    # one goal at a time, the next once a STATUS shows it taken: 10-20 a second here
    assert sent > 10, "the hold followed the sway"
    assert worst <= 0.0, (
        f"STATUS {age_steps * STEP_S * 1e3:.0f} ms old: the arm left the region by"
        f" {worst * 1e3:.3f} mm"
    )
