"""The status's ON_TARGET flag: an intercept whose re-solves have found goals on the target itself
for ``ON_TARGET_STEADY_S`` in all over the last ``ON_TARGET_WINDOW_S`` and now (a capture
script's cue to grab), cleared by the first re-solve that finds none."""

from __future__ import annotations

import math

from payload_ctrl.app.snapshot import arm_status_snapshot
from payload_ctrl.core.events import TargetFrame, TargetUpdate
from payload_ctrl.core.tracking import ON_TARGET_STEADY_S, ON_TARGET_WINDOW_S
from payload_ctrl.mavlink.status import PayloadStatusFlags
from tests.core.helpers import GCS, Run, status
from tests.core.test_intercept_out_of_reach import TARGET, leave_the_reach, stream

OUT_OF_REACH = (TARGET[0], TARGET[1], TARGET[2] + 0.3)
"""``TARGET`` 0.3 m lower: out of the arm's reach (``leave_the_reach``)."""


def _flag(run: Run) -> bool:
    flags = arm_status_snapshot(run.ctl.status(run.now)).flags
    return bool(flags & PayloadStatusFlags.ON_TARGET)


def _flags(run: Run, seconds: float) -> list[bool]:
    """``TARGET`` streamed for ``seconds``; the flag at each 10 ms step, as the core says it."""
    seen: list[bool] = []

    def look() -> None:
        assert _flag(run) == run.ctl.steadily_on_target(run.now)
        seen.append(_flag(run))

    stream(run, TARGET, seconds, look)
    return seen


def test_the_flag_shows_only_after_the_intercept_has_been_on_the_target_steadily():
    run = Run().booted()
    run.level_flight()
    assert not _flag(run), "no intercept"
    seen = _flags(run, 2.0)
    first = seen.index(True)
    steps = round(ON_TARGET_STEADY_S / 0.01)
    assert first >= steps - 1, "not before the steady time (one step of 10 ms)"
    assert all(seen[first:]), "and on from then"
    leave_the_reach(run)
    assert not _flag(run), "gone once the re-solves find no goal on it"
    stream(run, OUT_OF_REACH, ON_TARGET_WINDOW_S)
    back = _flags(run, 1.0)
    assert not any(back[: steps - 5]), "out for the window: the steady time counts from the start"
    assert back[-1]


def _heave(run: Run, seconds: float) -> tuple[list[bool], list[bool]]:
    """``TARGET`` heaving 0.2 m down and back each second, streamed for ``seconds`` (in reach
    about 0.3 s of each second); the flag and ``on_target_now`` at each 10 ms step."""
    flags: list[bool] = []
    now: list[bool] = []
    for i in range(round(seconds / 0.01)):
        if i % 5 == 0:
            down = 0.1 * (1.0 - math.cos(2.0 * math.pi * i * 0.01))
            run.send(
                TargetUpdate(
                    GCS, TargetFrame.LEVEL, (TARGET[0], TARGET[1], TARGET[2] + down), run.now - 90.0
                )
            )
            if run.commands():
                run.send(status(run.commands()[-1].joints_rad))
        run.attitude()
        flags.append(_flag(run))
        now.append(run.ctl._tracker.on_target_now())
    return flags, now


def _longest_run(values: list[bool]) -> int:
    return max(len(run) for run in "".join("1" if v else " " for v in values).split(" "))


def test_a_target_the_reach_has_again_and_again_gathers_its_steady_time_over_the_window():
    """A deck's heave brings the object through the arm's room in bursts of a few tenths of a
    second: asked for 0.5 s without a break, the flag never showed and the capture script never
    grabbed (6 of 500 deck missions)."""
    run = Run().booted()
    run.level_flight()
    flags, now = _heave(run, 5.0)
    assert 0 < _longest_run(now) * 0.01 < ON_TARGET_STEADY_S, "never 0.5 s without a break"
    assert not any(flags[:100]), "one pass (a vehicle closing on the object) is no cue"
    assert any(flags[100:]), "passes again and again are"
    assert all(n for f, n in zip(flags, now, strict=True) if f), "only while on the target now"
