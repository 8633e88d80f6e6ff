"""Whether the object keeps with the magnet: the camera's own fixes against the magnet's measured
positions at the fixes' moments, both in the arm frame, while the magnet is ON.

A grab is judged by these (``Tracker.grab_estimate``), not by the target's track, whose models are a
still, drifting or deck-borne object: one the magnet has taken moves as the magnet does (the arm,
the vehicle following a deck's heave), which none of them predicts, so the track ran 10-25 mm ahead
of it; and judged at every STATUS, the track's estimate was over-confident (grabs answered done
15-19 mm from the object). Each fix is taken into the arm frame with the vehicle and attitude at its
own stamp, less the magnet interpolated to that moment (the STATUS joints). A run of such offsets
that keep one constant offset and the camera's noise judges the grab once it has ``HELD_FIXES``: its
mean is the estimate, its error the configured fix noise (or the run's own scatter, where larger)
over its length. The run grows (up to ``HELD_RUN_FIXES`` over ``HELD_RUN_S``) and loses its oldest
fixes only where a new one breaks it. Judged at every STATUS, a window sliding over five fixes gave
a fresh look each quarter second, and one of them answered done 7 % of grabs of an object steady 20
mm from the magnet (a 10 mm camera); a growing run's looks tighten about the truth instead
(docs/missions.md, "Many looks, one grab"). An object passing by faster than about 0.35 m/s breaks
the run (its offset moves by 17 mm or more between fixes); one passing slower may keep it, but the
mean of a straight way's offsets is a point of that way: the object came at least that near the
magnet. Not so a curved way: an object circling 20 mm about the magnet, seen by a camera as noisy as
configured, keeps runs over half the circle whose means lie inside it (docs/missions.md gives the
figures). Distances in m, times in s (companion clock).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

from payload_ctrl.estimation.consistency import chi2_quantile_wh
from payload_ctrl.vectors import Vec3

HELD_FIXES = 5
"""The fewest fixes in a run (0.25 s of a 20 Hz camera) that judge a grab."""
HELD_RUN_FIXES = 40
"""The most fixes a run keeps (``HELD_RUN_S`` of a 20 Hz camera): its mean's error is then a sixth
of one fix's."""
HELD_RUN_S = 2.0
"""The oldest fix a run keeps (s before the newest): older ones are no look at the magnet now."""
HELD_SPAN_S = 0.5
"""The newest ``HELD_FIXES`` fixes of a run must be this recent (s): the camera still sees it."""
HELD_STEADY_P = 0.99
"""The run's spread about its mean is bounded by this quantile of the chi-square law of its
3 (n - 1) degrees of freedom, in units of the configured fix noise. A held
object seen by a 4 mm camera (10 mm configured) sums to about 0.5 a fix; one passing at v m/s adds
250 v^2 over five fixes, and more the longer the run."""
TRAIL_S = 0.5
"""How long (s) the magnet's measured positions are kept: longer than a fix's latency."""
TRAIL_GAP_S = 0.1
"""Two STATUSes further apart (s) than this bracket no fix: the magnet between is not known."""


HELD_BREAK_P = 0.999
"""The newest ``HELD_FIXES`` fixes break from the run's older ones when their means differ past
this quantile of the chi-square law of 3 degrees of freedom, in units of the fixes' own scatter
(pooled within the two parts; at least ``SCATTER_FLOOR_M``): an object the magnet takes jumps to
it by up to the 15 mm of a capture, which the configured 10 mm noise would take a second to see in
the run's spread, and a 4 mm camera's own scatter shows in a quarter second."""
SCATTER_FLOOR_M = 0.001
"""The least scatter (m, per axis) a break is judged against: a noiseless camera's is not zero."""

_STEADY_BOUND = {
    n: chi2_quantile_wh(HELD_STEADY_P, 3 * (n - 1)) for n in range(2, HELD_RUN_FIXES + 1)
}
"""A run of n fixes: the bound on its spread (units of the fix noise squared)."""
_BREAK_BOUND = chi2_quantile_wh(HELD_BREAK_P, 3)


def _mean_spread(offsets: Sequence[tuple[float, Vec3]]) -> tuple[Vec3, float]:
    """The offsets' mean (m) and their summed squared deviation from it (m^2)."""
    n = len(offsets)
    x = sum(o[0] for _, o in offsets) / n
    y = sum(o[1] for _, o in offsets) / n
    z = sum(o[2] for _, o in offsets) / n
    spread = sum((o[0] - x) ** 2 + (o[1] - y) ** 2 + (o[2] - z) ** 2 for _, o in offsets)
    return (x, y, z), spread


def _breaks(run: list[tuple[float, Vec3]]) -> bool:
    """Whether the newest ``HELD_FIXES`` fixes of ``run`` break from the older ones."""
    older, newest = run[:-HELD_FIXES], run[-HELD_FIXES:]
    (ax, ay, az), older_spread = _mean_spread(older)
    (bx, by, bz), newest_spread = _mean_spread(newest)
    pooled = (older_spread + newest_spread) / (3 * (len(run) - 2))
    variance = max(pooled, SCATTER_FLOOR_M * SCATTER_FLOOR_M)
    d2 = (bx - ax) ** 2 + (by - ay) ** 2 + (bz - az) ** 2
    return d2 > _BREAK_BOUND * variance * (1.0 / HELD_FIXES + 1.0 / len(older))


class ContactWindow:
    """The magnet's recent positions (``on_magnet``) and the run of fixes that kept one offset
    from it (``on_fix``), against fixes of ``fix_std_m`` (m, per axis) noise."""

    def __init__(self, fix_std_m: float) -> None:
        self.fix_std_m = fix_std_m
        """The configured fix noise (m, per axis): ``set_fix_noise`` changes it."""
        self._trail: deque[tuple[float, Vec3]] = deque()
        """(STATUS time s, the magnet m, arm frame), the magnet ON, oldest first."""
        self._run: deque[tuple[float, Vec3]] = deque(maxlen=HELD_RUN_FIXES)
        """(fix time s, the fix less the magnet then, m), oldest first: one offset."""
        self._pending: deque[tuple[float, Vec3]] = deque(maxlen=HELD_FIXES)
        """Fixes (time s, m) newer than the last STATUS: placed when the next one comes."""

    @property
    def watching(self) -> bool:
        """Whether the magnet has been seen ON lately (fixes are worth taking)."""
        return bool(self._trail)

    def clear(self) -> None:
        """Forget all: the magnet is off, or the track it was judged against ended."""
        self._trail.clear()
        self._run.clear()
        self._pending.clear()

    def set_fix_noise(self, fix_std_m: float) -> None:
        """Judge fixes against ``fix_std_m`` (m, per axis) from now on: a run kept against
        another noise starts again."""
        if fix_std_m != self.fix_std_m:
            self.fix_std_m = fix_std_m
            self._run.clear()

    def on_magnet(self, now: float, magnet_m: Vec3) -> None:
        """The magnet, ON, measured at ``now`` (a STATUS)."""
        trail = self._trail
        if trail and now <= trail[-1][0]:
            return
        trail.append((now, magnet_m))
        while trail[0][0] < now - TRAIL_S:
            trail.popleft()
        pending = list(self._pending)
        self._pending.clear()
        for t, fix in pending:
            self.on_fix(t, fix)

    def magnet_at(self, t: float) -> Vec3 | None:
        """The magnet at ``t`` (s), between the two STATUSes about it; None outside them."""
        before = after = None
        for sample in self._trail:
            if sample[0] <= t:
                before = sample
            else:
                after = sample
                break
        if before is not None and before[0] == t:
            return before[1]
        if before is None or after is None or after[0] - before[0] > TRAIL_GAP_S:
            return None
        (t0, m0), (t1, m1) = before, after
        w = (t - t0) / (t1 - t0)
        return (
            m0[0] + w * (m1[0] - m0[0]),
            m0[1] + w * (m1[1] - m0[1]),
            m0[2] + w * (m1[2] - m0[2]),
        )

    def on_fix(self, t: float, fix_m: Vec3) -> None:
        """A fix of the object taken at ``t`` (s), in the arm frame as the vehicle was then;
        kept when the magnet is known at ``t``, or when the next STATUS places it. Fixes older
        than ``HELD_RUN_S`` leave the run; a fix that breaks its one offset cuts its oldest
        fixes until the rest keep one; newest fixes that break from the older ones
        (``HELD_BREAK_P``) cut the older ones."""
        if self._trail and t > self._trail[-1][0]:
            self._pending.append((t, fix_m))
            return
        magnet = self.magnet_at(t)
        run = self._run
        if magnet is None or (run and t <= run[-1][0]):
            return
        offset = (fix_m[0] - magnet[0], fix_m[1] - magnet[1], fix_m[2] - magnet[2])
        if not all(map(math.isfinite, offset)):
            return
        run.append((t, offset))
        while run[0][0] < t - HELD_RUN_S:
            run.popleft()
        variance = self.fix_std_m * self.fix_std_m
        while len(run) > 1 and _mean_spread(run)[1] > _STEADY_BOUND[len(run)] * variance:
            run.popleft()
        if len(run) >= HELD_FIXES + 2 and _breaks(list(run)):
            for _ in range(len(run) - HELD_FIXES):
                run.popleft()

    def held_offset(self, now: float) -> tuple[Vec3, float] | None:
        """The offset (m) the run of fixes kept from the magnet and its error (m, per axis: the
        larger of the fix noise and the run's own scatter, over its length), when the run has
        ``HELD_FIXES`` within ``HELD_SPAN_S`` up to ``now`` and keeps one offset; else None."""
        run = self._run
        n = len(run)
        if n < HELD_FIXES or run[-HELD_FIXES][0] < now - HELD_SPAN_S:
            return None
        mean, spread = _mean_spread(run)
        scatter_m = math.sqrt(spread / (3 * (n - 1)))
        return mean, max(self.fix_std_m, scatter_m) / math.sqrt(n)
