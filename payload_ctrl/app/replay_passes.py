"""The replay's passes of the loop: where and when the replayed process steps.

A format 2 recording holds the loop's passes: the replay runs the process at each of them and
only there (``RunPasses.recorded``). A format 1 recording, or a run on the emulated board, is
stepped as the loop would step on an idle machine (``RunPasses.computed``): at each input, each
timer and at least every ``MAX_WAIT_S``. Times are seconds on the recording process's clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from payload_ctrl.app.players import BoardPlayer, EmulatedBoardPort, MavlinkPlayer
from payload_ctrl.app.process import MAX_WAIT_S, SNAPSHOT_PERIOD_S, PayloadProcess
from payload_ctrl.app.recording import to_us
from payload_ctrl.app.replay_result import ReplayListener
from payload_ctrl.core.controller import Controller
from payload_ctrl.core.events import InputEvent, OutputEvent

STEP_S = 0.005
"""Simulated loop period (s) between recorded inputs (format 1, or the emulated board)."""
STALL_S = 2.5 * SNAPSHOT_PERIOD_S
"""A gap between the recorded loop's passes longer than this (s) is a stall: the loop takes the
core's status every ``SNAPSHOT_PERIOD_S``, so it did not run (stopped, or starved)."""


class ObservedController(Controller):
    """The core, unchanged, with every step told to a listener."""

    def __init__(
        self, core: Controller, hear: Callable[[float, InputEvent, list[OutputEvent]], None]
    ) -> None:
        super().__init__(core.settings)
        self._hear = hear

    def step(self, now: float, event: InputEvent) -> list[OutputEvent]:
        outputs = super().step(now, event)
        self._hear(now, event, outputs)
        return outputs


class RunPasses:
    """Drives one run's passes: tells each to the listeners, the progress now and then (bytes of
    the .tlog read, from ``base``, of ``total``), and sets the replayed clock (``clock[0]``, s)
    to each pass's time; no pass after ``cut_s``."""

    def __init__(
        self,
        listeners: list[ReplayListener],
        on_progress: Callable[[int, int], None] | None,
        total: int,
        base: int,
        clock: list[float],
        cut_s: float,
    ) -> None:
        self.listeners = listeners
        self.on_progress = on_progress
        self.total = total
        self.base = base
        self.clock = clock
        self.cut_s = cut_s

    def recorded(
        self,
        process: PayloadProcess,
        mav: MavlinkPlayer,
        board: BoardPlayer,
        start: float,
        stalls: list[tuple[float, float]],
    ) -> float:
        """Run the process at each pass the recording holds, and only there (format 2): the
        same ``now`` and the same inputs in each as on the flight; a gap between passes is a
        gap here too. Returns the last pass's time."""
        step, listeners, progress = process.step, self.listeners, self.on_progress
        cut = self.cut_s
        total = self.total
        base = self.base
        next_progress = 0
        clock = self.clock
        now = start
        while now <= cut:
            clock[0] = mav.now = now
            step(now)
            for listener in listeners:
                listener.tick(now, process)
            if progress is not None and mav.bytes_read >= next_progress:
                progress(base + mav.bytes_read, total)
                next_progress = mav.bytes_read + (1 << 20)
            nxt = min(mav.next_time, board.next_pass_time(now))
            if not math.isfinite(nxt):
                break
            if nxt - now > STALL_S:
                stalls.append((now, nxt - now))
            now = max(now, nxt)  # the same: more packets at this pass than a pass reads
        return now

    def computed(
        self,
        process: PayloadProcess,
        mav: MavlinkPlayer,
        board: BoardPlayer | EmulatedBoardPort,
        start: float,
        stalls: list[tuple[float, float]],
    ) -> float:
        """Run the process as its loop would run on an idle machine: at each input, each timer
        and at least every ``MAX_WAIT_S`` (format 1, or the emulated board); a gap of more than
        ``STALL_S`` in the records is a stall, no pass in it. Returns the last pass's time."""
        step, listeners, progress = process.step, self.listeners, self.on_progress
        core, component = process.core, process.component
        next_wakeup_s = core.next_wakeup_s
        played = board if isinstance(board, BoardPlayer) else None
        # as the live loop: it wakes for input, for timers, or after MAX_WAIT_S; the emulated
        # board runs on its own time: poll it often
        cap = MAX_WAIT_S if played is not None else STEP_S
        total = self.total
        base = self.base
        next_progress = 0
        now = last = start
        last_record = start
        next_snapshot = -math.inf  # as the process's own: a snapshot every period
        clock = self.clock
        while True:
            now = to_us(now) / 1e6
            clock[0] = mav.now = now
            step(now)
            if now >= next_snapshot:
                next_snapshot = now + SNAPSHOT_PERIOD_S
            for listener in listeners:
                listener.tick(now, process)
            if progress is not None and mav.bytes_read >= next_progress:
                progress(base + mav.bytes_read, total)
                next_progress = mav.bytes_read + (1 << 20)
            nxt_input = mav.next_time
            if played is not None:
                nxt_input = min(nxt_input, played.next_time)
            if math.isfinite(nxt_input):
                last = now
                if nxt_input <= now:
                    last_record = nxt_input
                if nxt_input - max(last_record, now) > STALL_S and nxt_input > now:
                    stalls.append((now, nxt_input - now))  # the loop did not run in between
                    last_record = now = nxt_input
                    continue
                timers = min(next_wakeup_s(now), component.next_due_s, next_snapshot)
                if timers <= now:
                    timers = math.inf
                now = max(min(nxt_input, timers, now + cap), now + 1e-6)
                if now >= nxt_input:
                    last_record = nxt_input
            else:
                tail = after_the_last_record(now, last)
                if tail is None:
                    break
                now = tail
        return now


def after_the_last_record(now: float, last: float) -> float | None:
    """The next pass (s) once no record is left: one at ``STEP_S`` after ``last`` (the last pass
    that had a record to come), then none (None). Compared in whole us, as the clock is kept: in
    Unix seconds ``last + STEP_S`` can lie an ulp above its own rounding, and a run that waited
    for the clock to pass it would never end."""
    end_us = to_us(last + STEP_S)
    return end_us / 1e6 if to_us(now) < end_us else None
