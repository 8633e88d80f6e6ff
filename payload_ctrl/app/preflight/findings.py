"""A preflight check's outcome: the verdicts, one line of the table, the exit status."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class CheckVerdict(Enum):
    """A check's outcome; SKIP: not applicable here (affects nothing)."""

    PASS = "pass"
    WARN = "warn"
    FAIL = "fail"
    SKIP = "skip"


@dataclass(frozen=True, slots=True)
class Finding:
    """One line of the preflight table: what was checked, the verdict, what was seen, what to do."""

    check: str
    verdict: CheckVerdict
    detail: str
    todo: str = ""


def exit_status(findings: list[Finding]) -> int:
    """0 every check passed (or was skipped), 1 a warning, 2 a failure."""
    verdicts = {f.verdict for f in findings}
    return 2 if CheckVerdict.FAIL in verdicts else 1 if CheckVerdict.WARN in verdicts else 0
