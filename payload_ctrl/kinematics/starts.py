"""Where the servos may be when a new command lands: the measured pose, moved on since toward
the goals they were sent.

A STATUS is old when the next command lands, and its Present Positions were read one servo at a
time. Meanwhile each servo went on from its reading toward the goal in force at that goal's
Moving Speed, and a goal released later may have replaced it at any moment. ``WayStarts`` bounds
each joint, ``t`` seconds after its reading, by what any such schedule can do in that time, and
the joints by one clock: where they can be together at a landing ``tau`` seconds after the first
reading is the joint box ``reach_box`` gives. ``path.way_violation`` checks the way from the
corners of such boxes over every ``tau``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from payload_ctrl.kinematics.arm import SPEED_UNIT_RAD_S, ArmModel
from payload_ctrl.vectors import Vec3

Cell = tuple[tuple[float, float], ...]
"""For each goal turned to (oldest first), the least and most time (s) it was in force before
the next took over (the last: before the new command lands); inf: long enough to arrive. The
first goal's time counts from joint 1's reading."""

READ_GAP_S = (0.00229, 0.0038)
"""Least and most time (s) from the board's reading of one servo to its reading of the next: its
poll reads joint 1, 2 and 3 in turn, the rest of one servo's answer (19 bytes, 29 for the servo
whose Torque Enable is checked in turn), the next READ (8 bytes) and that servo's return delay
(0-0.5 ms) at the servo bus's 117,647 bit/s: 2.295-3.65 ms, and the main loop's pass between
(0.1 ms seen on the flashed binary). A STATUS shows only a poll with nothing else between its
readings (docs/board-protocol.md "Servo side"). A board built for another servo baud reads
them closer: not covered."""


@dataclass(frozen=True, slots=True)
class Turning:
    """An arm goal the servos may be turning to: its goal ticks (rad) and the speeds (rad/s,
    whole Moving Speed units) it was sent with; None: not known (the firmware's own park after a
    reboot), from one unit up to each joint's speed limit."""

    goal: Vec3
    speeds: Vec3 | None


def _moved(x: float, goal: float, travel: float) -> float:
    """``x`` (rad) moved ``travel`` (rad, >= 0, may be inf) toward ``goal``, stopping there."""
    return x + math.copysign(min(travel, abs(goal - x)), goal - x)


@dataclass(frozen=True, slots=True)
class WayStarts:
    """Where a new way may begin: the ``measured`` pose (rad) and the goals ``turning`` (oldest
    first) the servos may have turned to since it was read; none when they stand there."""

    measured: Vec3
    turning: tuple[Turning, ...] = ()
    speed_limits: Vec3 = (math.inf, math.inf, math.inf)
    """Each joint's speed limit (rad/s), for a goal sent at speeds not known."""

    @classmethod
    def for_arm(cls, arm: ArmModel, measured: Vec3, turning: tuple[Turning, ...]) -> WayStarts:
        """``measured`` and ``turning`` for ``arm``, whose speed limits bound a goal's unknown
        speeds."""
        return cls(measured, turning, arm.max_speeds_rad_s)

    @property
    def poses(self) -> tuple[Vec3, ...]:
        """The measured pose, then each goal turned to."""
        return (self.measured, *(t.goal for t in self.turning))

    def _speeds(self, turning: Turning, i: int) -> tuple[float, float]:
        """The least and most speed (rad/s) joint ``i`` turns at toward ``turning``."""
        if turning.speeds is None:
            return SPEED_UNIT_RAD_S, self.speed_limits[i]
        return turning.speeds[i], turning.speeds[i]

    def first_cell(self) -> Cell:
        """Every schedule: each goal in force for any time."""
        return ((0.0, math.inf),) * len(self.turning)

    def reach_box(self, cell: Cell) -> tuple[Vec3, Vec3]:
        """The joint box (least, most; rad) the servos are in at the landing, for every schedule
        in ``cell``. Joint ``i`` was read ``i`` gaps (``READ_GAP_S``) after joint 1, so it
        turned to the first goal that much less. A servo's move toward a goal is monotone in
        where it began and in how far it may go, so the ends of each range bound the next."""
        least, most = READ_GAP_S
        lo: list[float] = []
        hi: list[float] = []
        for i in range(3):
            low = high = self.measured[i]
            for k, (turning, (t_from, t_to)) in enumerate(zip(self.turning, cell, strict=True)):
                if k == 0:
                    t_from, t_to = max(0.0, t_from - i * most), max(0.0, t_to - i * least)
                slow, fast = self._speeds(turning, i)
                goal = turning.goal[i]
                near, far = slow * t_from, fast * t_to
                low = min(_moved(low, goal, near), _moved(low, goal, far))
                high = max(_moved(high, goal, near), _moved(high, goal, far))
            lo.append(low)
            hi.append(high)
        return (lo[0], lo[1], lo[2]), (hi[0], hi[1], hi[2])

    def arrived_s(self, k: int) -> float:
        """How long (s) goal ``k`` in force brings every joint onto it, from anywhere between
        the measured pose and the goals."""
        longest = 0.0
        turning = self.turning[k]
        for i in range(3):
            values = [t.goal[i] for t in self.turning] + [self.measured[i]]
            goal = turning.goal[i]
            farthest = max(max(values) - goal, goal - min(values))
            longest = max(longest, farthest / self._speeds(turning, i)[0])
        return longest + (2 * READ_GAP_S[1] if k == 0 else 0.0)

    def split(self, cell: Cell) -> tuple[Cell, Cell] | None:
        """``cell`` in two, across the goal whose time range can move the servos most: first
        into before and after it surely arrived, then in halves; None when every goal's time
        is known to have brought the servos onto it or no range is left."""
        best, best_k, at = 0.0, -1, 0.0
        for k, (t_from, t_to) in enumerate(cell):
            arrived = self.arrived_s(k)
            if t_from >= arrived or t_to == t_from:
                continue
            if t_to > arrived:
                score, middle = math.inf, arrived
            else:
                fastest = max(self._speeds(self.turning[k], i)[1] for i in range(3))
                score, middle = (t_to - t_from) * fastest, 0.5 * (t_from + t_to)
            if score > best:
                best, best_k, at = score, k, middle
        if best_k < 0:
            return None
        t_from, t_to = cell[best_k]
        before = (*cell[:best_k], (t_from, at), *cell[best_k + 1 :])
        after = (*cell[:best_k], (at, t_to), *cell[best_k + 1 :])
        return before, after
