"""The emulated board's own truth, sampled in a thread: servo horns and magnet, every 10 ms.

System tests judge by it, never by what the controller reports: motion (horn travel), magnet
changes, poses outside the work region.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from dataclasses import dataclass, field

from mcu_emulator.runner import EmulatedBoard
from payload_ctrl.kinematics import default_arm, default_region, forward

ARM = default_arm()
REGION = default_region()
STILL_TICKS = 1.5
"""Horn travel (ticks) that counts as motion (the servo model settles within a tick)."""
REGION_TOLERANCE_M = 0.0014
"""How far (m) a horn pose may stand outside the region before it counts as a violation: the
droop bound of docs/controller.md ("The work region on the servos' way"), which the core does
not model and the emulated AX-12A does (the horn hangs off its profile by its compliance band
under gravity; the way starts from the servo's profile, not the measured, one STATUS old pose).
The core checks the way the servos take (payload_ctrl/kinematics/path.py: a polyline in joint
space, to 10 um), which the kinematics tests hold to no tolerance; a soak beside a loaded CPU
saw a horn 0.171 mm outside while the arm slid along a face on the physical vehicle's sway. The
soaks print the worst sample outside, so a growing excursion shows before it counts."""


JUDGED_REGION = REGION.inset(-REGION_TOLERANCE_M)
"""The work region as judged: ``REGION`` grown by ``REGION_TOLERANCE_M`` on every face."""


@dataclass
class Sample:
    t: float
    ticks: tuple[float, float, float]
    holding: bool


@dataclass
class Truth:
    """The board's horns and magnet, sampled every 10 ms in a thread."""

    board: EmulatedBoard
    samples: list[Sample] = field(default_factory=list)
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.01):
            self.samples.append(
                Sample(time.time(), self.board.servo_ticks(), self.board.magnet_holding())
            )

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)

    def between(self, t0: float, t1: float = math.inf) -> list[Sample]:
        return [s for s in self.samples if t0 <= s.t <= t1]

    def moved(self, t0: float, t1: float = math.inf) -> float:
        """Largest horn travel (ticks) of any servo within the window."""
        window = self.between(t0, t1)
        assert len(window) >= 10, "too few samples of the board's truth"
        return max(
            max(s.ticks[i] for s in window) - min(s.ticks[i] for s in window) for i in range(3)
        )

    def magnet_changes(self, t0: float = 0.0) -> list[tuple[float, bool]]:
        out: list[tuple[float, bool]] = []
        window = self.between(t0)
        for a, b in itertools.pairwise(window):
            if a.holding != b.holding:
                out.append((b.t, b.holding))
        return out

    @staticmethod
    def outside_by_m(sample: Sample) -> float:
        """How far (m, to 1 um) ``sample``'s horns stand outside the configured region (0: in;
        the judged one is this grown by ``REGION_TOLERANCE_M``)."""
        q = tuple(ARM.joints[i].tick_to_angle(sample.ticks[i]) for i in range(3))
        pose = forward(ARM, q)  # type: ignore[arg-type]
        points = (pose.joint2, pose.joint3, pose.end_effector)
        if REGION.pose_safe(*points):
            return 0.0
        lo, hi = 0.0, 0.05
        while hi - lo > 1e-6:
            mid = (lo + hi) / 2
            inside = REGION.inset(-mid).pose_safe(*points)
            lo, hi = (lo, mid) if inside else (mid, hi)
        return hi

    def region_violations(self, t0: float = 0.0, t1: float = math.inf) -> list[Sample]:
        bad = []
        for s in self.between(t0, t1):
            q = tuple(ARM.joints[i].tick_to_angle(s.ticks[i]) for i in range(3))
            pose = forward(ARM, q)  # type: ignore[arg-type]
            if JUDGED_REGION.pose_violation(pose.joint2, pose.joint3, pose.end_effector):
                bad.append(s)
        return bad
