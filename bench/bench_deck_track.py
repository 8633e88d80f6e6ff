"""How well the target track predicts an object on a deck, and how honestly it says so.

Seeded seas (``sitl_scripts.deck``: significant height 0.1-1.25 m, sea state 2-3) seen by the
simulated vision source (``sitl_scripts.vision``: 20 Hz, 30 ms latency, 4 mm noise, 5 %
dropouts); every 10 ms from 5 s to 20 s, the track's prediction of the object at that moment
(what a grab is judged by) against the truth. Printed per axis (north, east, down), for the
model set (``predict_motion``) and for the constant-velocity filter (``predict``, the floor):
the RMS error, and the mean of the error squared over the stated variance (scaled by the
innovations: 1 is honest, above 1 over-confident); and how heavy the vertical error's tail is.

Seeds are ``base .. base + seas - 1`` (default base: fresh and printed).
Run: ``python bench/bench_deck_track.py`` (10 seas, as ``make bench``), ``--seas N``,
``--base B``. docs/attitude-filter.md "The model set" has a run.
"""

from __future__ import annotations

import math
import random
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from payload_ctrl.estimation.target_track import TargetPrediction, TargetTracker
from payload_ctrl.tools.args import Parser
from sitl_scripts.deck import SEA_STATE_HS_M, Deck
from sitl_scripts.vision import VisionSource
from tests.settings import target_track_config

FIX_HZ = 20.0
STEP_S = 0.01
JUDGED_FROM_S, END_S = 5.0, 20.0
AXES = ("north", "east", "down")


class Tally:
    """Sums of the error squared and of its ratio to the stated variance, per axis."""

    def __init__(self) -> None:
        self.error2 = [0.0, 0.0, 0.0]
        self.nees = [0.0, 0.0, 0.0]
        self.count = 0
        self.down_z: list[float] = []
        """The vertical error over its stated standard deviation, each moment."""

    def add(self, predicted: TargetPrediction, truth: tuple[float, float, float]) -> None:
        for a in range(3):
            e2 = (predicted.position[a] - truth[a]) ** 2
            stated = predicted.position_var[a] * predicted.noise_scale
            self.error2[a] += e2
            self.nees[a] += e2 / stated
        self.count += 1
        self.down_z.append(math.sqrt(e2 / stated))  # the last axis: down

    def down_tail(self) -> float:
        """The 99th percentile of the vertical error in stated standard deviations."""
        ordered = sorted(self.down_z)
        return ordered[int(0.99 * (len(ordered) - 1))]

    def rms_mm(self, axis: int) -> float:
        return 1e3 * math.sqrt(self.error2[axis] / self.count)

    def line(self, name: str) -> str:
        parts = [
            f"{AXES[a]} {self.rms_mm(a):5.1f} mm (x{self.nees[a] / self.count:4.2f})"
            for a in range(3)
        ]
        return f"  {name:18} " + ", ".join(parts)


def one_sea(seed: int, model_set: Tally, constant_velocity: Tally) -> None:
    """Track one seeded sea and add its moments to the tallies."""
    rng = random.Random(seed)
    lo, hi = SEA_STATE_HS_M[2][0], SEA_STATE_HS_M[3][1]
    deck = Deck(rng.uniform(lo, hi), seed=seed, heading_rad=rng.uniform(-math.pi, math.pi))
    vision = VisionSource(deck.at(0.0), noise_m=0.004, dropout=0.05, latency_s=0.03, seed=seed)
    tracker = TargetTracker(target_track_config())
    next_frame = 0.0
    for k in range(round(END_S / STEP_S) + 1):
        t = k * STEP_S
        if t >= next_frame - 1e-9:
            next_frame += 1.0 / FIX_HZ
            vision.observe_point(t, deck.at(t))
        for stamp, fix in vision.due(t):
            tracker.update(stamp, fix)
        if t >= JUDGED_FROM_S:
            truth = deck.at(t)
            by_models, by_velocity = tracker.predict_motion(t), tracker.predict(t)
            if by_models is not None and by_velocity is not None:
                model_set.add(by_models, truth)
                constant_velocity.add(by_velocity, truth)


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="python bench/bench_deck_track.py", description=__doc__)
    parser.add_argument("--seas", type=int, default=10, help="seeded seas")
    parser.add_argument("--base", type=int, default=None, help="first seed (default: random)")
    args = parser.parse_args(argv)
    if args.seas < 1:
        parser.error("--seas takes a positive number")
    base = args.base if args.base is not None else random.SystemRandom().randrange(10**6, 10**7)
    print(f"seas {base}..{base + args.seas - 1} (--base {base}): the object predicted to each")
    print("moment, RMS error per axis (x the error squared over the stated variance)")
    start = time.perf_counter()
    model_set, constant_velocity = Tally(), Tally()
    for seed in range(base, base + args.seas):
        one_sea(seed, model_set, constant_velocity)
    print(model_set.line("model set"))
    print(constant_velocity.line("constant velocity"))
    ratio = model_set.rms_mm(2) / constant_velocity.rms_mm(2)
    print(f"  down: the model set's error {ratio:.2f}x the constant-velocity filter's (the floor)")
    print(
        f"  down: the 99th percentile of the error, {model_set.down_tail():.2f} stated standard"
        f" deviations (the constant-velocity filter {constant_velocity.down_tail():.2f};"
        " a Gaussian's 2.58)"
    )
    print(f"({time.perf_counter() - start:.0f} s, {model_set.count} moments)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
