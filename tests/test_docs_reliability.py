"""docs/reliability.md stays true: every test its tables name exists."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "reliability.md"


def named_tests() -> list[tuple[str, str]]:
    """(file under tests/, function) of every test the tables name; ``::name`` alone means the
    file named before it in the same cell."""
    out = []
    for line in DOC.read_text(encoding="utf-8").splitlines():
        if not line.startswith("|"):
            continue
        path = ""
        for ref in re.findall(r"`([\w/.]*::\w+)(?:\[\w+\])?`", line):
            file, _, name = ref.partition("::")
            path = file or path
            out.append((path, name))
    return out


def test_every_test_named_in_the_reliability_tables_exists():
    refs = named_tests()
    assert len(refs) >= 30
    missing = []
    for path, name in refs:
        source = ROOT / "tests" / path
        names = (
            {
                n.name
                for n in ast.walk(ast.parse(source.read_text()))
                if isinstance(n, ast.FunctionDef)
            }
            if source.is_file()
            else set()
        )
        if name not in names:
            missing.append(f"{path}::{name}")
    assert missing == []
