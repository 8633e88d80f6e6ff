"""Modules a maintainer can hold in their head: none over ``MAX_LINES`` without a stated reason,
and the classes every message passes through under ``MAX_CLASS_LINES``.

A module that grows past the mark is split by job (one file, one job) or given its reason here,
where a reviewer sees it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TREES = ("payload_ctrl", "mcu_emulator", "mavlink_defs", "sitl_scripts", "bench", "tests", "docs")
GENERATED = ("mavlink_defs/generated",)
"""Code written by a generator (mavgen's dialect module), not by hand."""
MAX_LINES = 600
MAX_CLASS_LINES = 400

REASONS: dict[str, str] = {
    "bench/mutate_safety.py": (
        "a table of ~120 mutations (each a file, an exact line, its bug and its tests) and a "
        "60-line runner: data read entry by entry, not logic"
    ),
    "tests/mavlink/test_component.py": (
        "the MAVLink component's behaviour test by test, each independent (COMMAND protocol, "
        "streams, STATUSTEXT budget); split by topic when it grows further"
    ),
    "tests/core/test_controller.py": (
        "the dispatcher's behaviour request by request, each test independent; split by topic "
        "when it grows further"
    ),
}
"""Modules over ``MAX_LINES`` and why (path relative to the tree's root)."""

CLASSES = (
    ("payload_ctrl/core/controller.py", "Controller"),
    ("payload_ctrl/mavlink/component.py", "MavlinkComponent"),
    ("payload_ctrl/app/process.py", "PayloadProcess"),
)
"""The classes every message passes through: thin dispatchers over parts with one job each."""


def _modules() -> list[Path]:
    found = []
    for tree in TREES:
        for path in sorted((ROOT / tree).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if not rel.startswith(GENERATED) and "__pycache__" not in rel:
                found.append(path)
    return found


def _lines(path: Path) -> int:
    return len(path.read_text(encoding="utf-8").splitlines())


def test_no_module_is_over_the_mark_without_a_reason() -> None:
    over = {p.relative_to(ROOT).as_posix(): _lines(p) for p in _modules() if _lines(p) > MAX_LINES}
    unexplained = {path: n for path, n in over.items() if path not in REASONS}
    assert not unexplained, f"over {MAX_LINES} lines with no reason in REASONS: {unexplained}"
    stale = sorted(set(REASONS) - set(over))
    assert not stale, f"under the mark now (or gone): take them out of REASONS: {stale}"


@pytest.mark.parametrize(("path", "name"), CLASSES)
def test_the_dispatchers_stay_thin(path: str, name: str) -> None:
    tree = ast.parse((ROOT / path).read_text(encoding="utf-8"))
    [cls] = [n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == name]
    assert cls.end_lineno is not None
    size = cls.end_lineno - cls.lineno + 1
    assert size <= MAX_CLASS_LINES, f"{name} is {size} lines: split a job out of it"
