"""An intercept whose target has left the arm's reach (no point of its predicted path reachable)
refuses the target as it is: it sends no goal and says nothing is on the target."""

from __future__ import annotations

from collections.abc import Callable

from payload_ctrl.core.events import TargetFrame, TargetRefused, TargetUpdate
from tests.core.helpers import GCS, Run, status

TARGET = (0.10, 0.05, 0.24)
"""A still object in the level frame (m), well inside the arm's reach."""


def stream(
    run: Run,
    target: tuple[float, float, float],
    seconds: float,
    each: Callable[[], None] = lambda: None,
) -> None:
    """``target`` streamed at 20 Hz for ``seconds``, the board on each goal; ``each`` called
    after every 10 ms step."""
    for i in range(round(seconds / 0.01)):
        if i % 5 == 0:
            run.send(TargetUpdate(GCS, TargetFrame.LEVEL, target, run.now - 90.0))
            if run.commands():
                run.send(status(run.commands()[-1].joints_rad))
        run.attitude()
        each()


def leave_the_reach(run: Run) -> None:
    """The target moved 0.3 m down, out of reach, over a second, then still there 0.5 s."""
    for k in range(21):
        stream(run, (TARGET[0], TARGET[1], TARGET[2] + 0.3 * k / 20), 0.05)
    stream(run, (TARGET[0], TARGET[1], TARGET[2] + 0.3), 0.5)


def _refusals(run: Run) -> list[TargetRefused]:
    return [o for _, o in run.outputs if isinstance(o, TargetRefused)]


def test_an_intercept_whose_target_left_the_reach_neither_claims_it_nor_goes_back():
    """Before, the re-solves fell back to the point the intercept began at (its first fix) and
    claimed a goal on the target there: the arm went back to where the object had been."""
    run = Run().booted()
    run.level_flight()
    stream(run, TARGET, 1.0)
    first_goal = run.commands()[-1].joints_rad
    sent = len(run.commands())
    refused = len(_refusals(run))
    leave_the_reach(run)
    assert not run.ctl.grab_outlook(run.now)[0], "nothing is on the target"
    late = run.commands()[sent:]
    assert all(
        max(abs(a - b) for a, b in zip(c.joints_rad, first_goal, strict=True)) > 0.05
        for c in late[-3:]
    ), "no goal back at the intercept's start"
    texts = [r.text for r in _refusals(run)[refused:]]
    assert texts and texts[-1].startswith("out of reach"), texts[-3:]
