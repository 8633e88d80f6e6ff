"""Whether the object keeps with the magnet: the camera's own fixes against the magnet's measured
positions at the fixes' moments, both in the arm frame, while the magnet is ON.

A grab is judged by these (``Tracker.grab_estimate``), not by the target's track, whose models
are a still, drifting or deck-borne object: one the magnet has taken moves as the magnet does
(the arm, the vehicle following a deck's heave), which none of them predicts, so the track ran
10-25 mm ahead of it; and judged at every STATUS, the track's estimate was over-confident (grabs
answered done 15-19 mm from the object). The last ``HELD_FIXES`` fixes, each taken into the arm
frame with the vehicle and attitude at its own stamp and less the magnet interpolated to that
moment (the STATUS joints), must be one constant offset and the camera's noise (their scatter
within ``HELD_STEADY_CHI2`` of the configured fix noise); their mean is then the estimate, its
error the configured fix noise (or the fixes' own scatter, where larger) over their number. An
object passing by faster than about 0.35 m/s fails the test (its offset moves by 17 mm or more
between fixes); one passing slower may pass it, but the mean of a straight way's offsets is a
point of that way: the object came at least that near the magnet. Distances in m, times in s
(companion clock).
"""

from __future__ import annotations

import math
from collections import deque

from payload_ctrl.vectors import Vec3

HELD_FIXES = 5
"""How many fixes in a row (0.25 s of a 20 Hz camera) must keep one offset from the magnet."""
HELD_SPAN_S = 0.5
"""The most (s) those fixes may span: older ones are no look at the magnet now."""
HELD_STEADY_CHI2 = 26.2
"""The chi-square bound on the fixes' spread about their mean, in units of the configured fix
noise: its 0.99 quantile for 3 (``HELD_FIXES`` - 1) = 12 degrees of freedom. A held object seen by
a 4 mm camera (10 mm configured) sums to about 2; one passing at v m/s adds about 250 v^2."""
TRAIL_S = 0.5
"""How long (s) the magnet's measured positions are kept: longer than a fix's latency."""
TRAIL_GAP_S = 0.1
"""Two STATUSes further apart (s) than this bracket no fix: the magnet between is not known."""


class ContactWindow:
    """The magnet's recent positions (``on_magnet``) and the fixes' offsets from it (``on_fix``)."""

    def __init__(self) -> None:
        self._trail: deque[tuple[float, Vec3]] = deque()
        """(STATUS time s, the magnet m, arm frame), the magnet ON, oldest first."""
        self._offsets: deque[tuple[float, Vec3]] = deque(maxlen=HELD_FIXES)
        """(fix time s, the fix less the magnet then, m), oldest first."""
        self._pending: deque[tuple[float, Vec3]] = deque(maxlen=HELD_FIXES)
        """Fixes (time s, m) newer than the last STATUS: placed when the next one comes."""

    @property
    def watching(self) -> bool:
        """Whether the magnet has been seen ON lately (fixes are worth taking)."""
        return bool(self._trail)

    def clear(self) -> None:
        """Forget all: the magnet is off, or the track it was judged against ended."""
        self._trail.clear()
        self._offsets.clear()
        self._pending.clear()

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
        kept when the magnet is known at ``t``, or when the next STATUS places it."""
        if self._trail and t > self._trail[-1][0]:
            self._pending.append((t, fix_m))
            return
        magnet = self.magnet_at(t)
        if magnet is None or (self._offsets and t <= self._offsets[-1][0]):
            return
        self._offsets.append(
            (t, (fix_m[0] - magnet[0], fix_m[1] - magnet[1], fix_m[2] - magnet[2]))
        )

    def held_offset(self, now: float, fix_std_m: float) -> tuple[Vec3, float] | None:
        """The offset (m) the last ``HELD_FIXES`` fixes kept from the magnet and its error (m,
        per axis: the larger of ``fix_std_m`` and the fixes' own scatter, over their number),
        when they span no more than ``HELD_SPAN_S`` up to ``now`` and scatter about it as fixes
        of ``fix_std_m`` (m, per axis) would; None otherwise."""
        offsets = self._offsets
        if len(offsets) < HELD_FIXES or offsets[0][0] < now - HELD_SPAN_S:
            return None
        n = len(offsets)
        mean = tuple(sum(o[1][i] for o in offsets) / n for i in range(3))
        spread = sum((o[1][i] - mean[i]) ** 2 for o in offsets for i in range(3))
        if not math.isfinite(spread) or spread > HELD_STEADY_CHI2 * fix_std_m * fix_std_m:
            return None
        scatter_m = math.sqrt(spread / (3 * (n - 1)))
        return (mean[0], mean[1], mean[2]), max(fix_std_m, scatter_m) / math.sqrt(n)
