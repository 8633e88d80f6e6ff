"""The status's ON_TARGET flag: an intercept whose re-solves have found goals on the target itself
for ``ON_TARGET_STEADY_S`` without a break (a capture script's cue to grab), cleared by the first
re-solve that finds none."""

from __future__ import annotations

from payload_ctrl.app.snapshot import arm_status_snapshot
from payload_ctrl.core.tracking import ON_TARGET_STEADY_S
from payload_ctrl.mavlink.status import PayloadStatusFlags
from tests.core.helpers import Run
from tests.core.test_intercept_out_of_reach import TARGET, leave_the_reach, stream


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
    back = _flags(run, 1.0)
    assert not any(back[: steps - 5]), "the steady time counts again from the start"
    assert back[-1]
