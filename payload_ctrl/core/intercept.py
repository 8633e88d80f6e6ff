"""Where to meet a moving target: the earliest point of its path the arm can reach in time.

The fixed-point iteration ``tau <- T(p(now + tau))`` diverges when the target moves faster than the
arm can follow, or leaves the reach on the way. Scanning the predicted path instead is robust:
for ``tau`` in steps up to a horizon, the first point whose travel time ``T(p)`` is at most ``tau``
is where the arm arrives first and waits; when no point of the horizon can be made in time, the
reachable point with the smallest lateness ``T(p) - tau`` is the best try.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

from payload_ctrl.vectors import Vec3


class Meeting(NamedTuple):
    """Where (tracking frame, m) and after how long (s) to meet; ``in_time`` when the arm wins."""

    point: Vec3
    tau_s: float
    in_time: bool


def earliest_meeting(
    predict: Callable[[float], Vec3 | None],
    travel_time_s: Callable[[Vec3], float],
    horizon_s: float = 3.0,
    step_s: float = 0.05,
) -> Meeting | None:
    """The meeting point on the target's predicted path.

    Parameters
    ----------
    predict:
        Target position (m) ``tau`` seconds from now, or None when there is no track.
    travel_time_s:
        The arm's travel time (s) to a point; ``inf`` when it cannot go there.
    horizon_s, step_s:
        How far ahead and how finely (s) the path is scanned.

    Returns
    -------
    Meeting | None
        None when no point of the horizon is reachable at all.
    """
    best: Meeting | None = None
    best_late = math.inf
    steps = max(1, round(horizon_s / step_s))
    for k in range(steps + 1):
        tau = k * step_s
        point = predict(tau)
        if point is None:
            return None
        needed = travel_time_s(point)
        if not math.isfinite(needed):
            continue
        if needed <= tau:
            return Meeting(point, tau, True)
        late = needed - tau
        if late < best_late:
            best, best_late = Meeting(point, tau, False), late
    return best
