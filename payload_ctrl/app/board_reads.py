"""What the core gets of the reports one read of the board link gave."""

from __future__ import annotations

from payload_ctrl.board.convert import status_event
from payload_ctrl.board.reports import Report, StatusReport
from payload_ctrl.core.session import board_fault
from payload_ctrl.kinematics.arm import ArmModel


def latest_reports(reports: list[Report], arm: ArmModel) -> list[Report]:
    """``reports`` without the STATUSes a later STATUS of the same read supersedes.

    Reports read together arrive at one ``now``: after a gap in the loop a read can hold
    seconds of STATUS, and feeding the old ones as fresh would let the core judge a move
    late (timed out) before it sees the STATUS that says it arrived. Refusals all stay, in
    order, and so does a STATUS reporting a servo fault (a fault is never lost, and it fails
    the request whatever came after); the superseded statuses are still recorded in the
    .board file as read. ``arm`` converts a STATUS to see its faults.
    """
    last = -1
    for i, report in enumerate(reports):
        if isinstance(report, StatusReport):
            last = i
    return [
        r
        for i, r in enumerate(reports)
        if i == last or not isinstance(r, StatusReport) or board_fault(status_event(r, arm))
    ]
