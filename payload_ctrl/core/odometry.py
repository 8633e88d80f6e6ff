"""How far the vehicle's position estimate has wandered from its own motion: the offset of
LOCAL_POSITION_NED from the same position carried on by its velocity alone.

A GNSS estimate wanders by centimetres a second (its error drifts; the vehicle does not), while
its velocity follows the vehicle's motion. A vision fix made in LOCAL_NED with that estimate
carries the wander too. Tracked as it comes, the object seems to move with the wander, and the
track lags that motion; taken out of each fix (``fix - offset(fix time)``) and put back at the
moment the arm acts (``+ offset(now)``), it cancels: the object is tracked in a frame carried by
the vehicle's velocity, and only the wander's change between those moments is left, which the
estimate itself brings back to the arm. With a velocity that is the estimate's own derivative
the offset stays constant, and nothing changes. Times in s (vehicle clock), positions in m.
"""

from __future__ import annotations

import math
from collections import deque

from payload_ctrl.core.events import VehiclePosition
from payload_ctrl.vectors import Vec3

HISTORY_S = 2.0
"""How far back (s) the offset is kept, for fixes that arrive late (a camera's latency)."""


class EstimateOffset:
    """The estimate minus its velocity-carried twin, from the LOCAL_POSITION_NED stream.

    Between two positions the twin moves by their mean velocity times the interval; over a gap
    longer than the one ``on_position`` is given, a velocity that is not finite, or the clock
    going back, it is not carried on: the offset stays as it was (a gap says nothing of the
    wander).
    """

    def __init__(self) -> None:
        self._last: VehiclePosition | None = None
        self._offset: Vec3 = (0.0, 0.0, 0.0)
        self._history: deque[tuple[float, Vec3]] = deque()

    def on_position(self, position: VehiclePosition, max_gap_s: float) -> None:
        """Take a LOCAL_POSITION_NED (finite position and time, checked by the caller); the
        twin is carried over at most ``max_gap_s`` (s) since the last."""
        last, t = self._last, position.time_boot_s
        if last is not None and t == last.time_boot_s:
            return  # the same report again
        if last is not None and t < last.time_boot_s:
            self._history.clear()  # a reboot: its clock and estimate start again
        elif last is not None and t - last.time_boot_s <= max_gap_s:
            v0, v1 = last.velocity_ned_m_s, position.velocity_ned_m_s
            if all(math.isfinite(v) for v in (*v0, *v1)):
                dt = t - last.time_boot_s
                p0, p1, o = last.position_ned_m, position.position_ned_m, self._offset
                self._offset = (
                    o[0] + (p1[0] - p0[0]) - 0.5 * (v0[0] + v1[0]) * dt,
                    o[1] + (p1[1] - p0[1]) - 0.5 * (v0[1] + v1[1]) * dt,
                    o[2] + (p1[2] - p0[2]) - 0.5 * (v0[2] + v1[2]) * dt,
                )
        self._last = position
        history = self._history
        history.append((t, self._offset))
        while history and history[0][0] < t - HISTORY_S:
            history.popleft()

    def latest(self) -> Vec3:
        """The offset (m, NED) at the latest position: what the estimate carries now."""
        return self._offset

    def at(self, time_s: float) -> Vec3:
        """The offset (m, NED) at vehicle time ``time_s``: between the positions around it
        (linear), the oldest kept before them, the latest after them; zero before any."""
        history = self._history
        if not history:
            return (0.0, 0.0, 0.0)
        if time_s >= history[-1][0]:
            return history[-1][1]
        if time_s <= history[0][0]:
            return history[0][1]
        after = next(k for k, (t, _) in enumerate(history) if t >= time_s)
        (t0, a), (t1, b) = history[after - 1], history[after]
        f = (time_s - t0) / (t1 - t0)
        return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2]))
