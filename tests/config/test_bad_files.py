"""A bad configuration file at start: one line naming the file and what is wrong, exit 2.

Each case runs the real command line (``payload-ctrl run --config FILE``): the file is refused
before any link is opened, and the file itself is left as it was.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from payload_ctrl.config import dump_toml, load_config, load_config_text
from payload_ctrl.errors import ConfigError

DUMP = dump_toml(load_config_text("[arm.j1]\nzero_tick = 500.0\n"))
CASES = {
    "empty": ("", "sets no setting (empty or cut short?)"),
    "only comments": ("# all of it commented out\n# [arm.j1]\n", "sets no setting"),
    "cut short at a line": (DUMP[: DUMP.index("[arm.j2]")], "cut short: a dump ends with the line"),
    "cut short mid-line": (DUMP[: DUMP.index("zero_tick = 5") + 9], "not valid TOML"),
    "garbage": (
        "\x00\x01binary\xff".encode("latin-1").decode("utf-8", "replace"),
        "not valid TOML",
    ),
    "deeply nested": ("x = " + "[" * 100_000 + "]" * 100_000 + "\n", "nested too deeply"),
    "deeply nested tables": ("x = " + "{a = " * 50_000 + "1" + "}" * 50_000, "nested too deeply"),
}


@pytest.mark.parametrize("name", CASES)
def test_a_bad_file_is_one_clear_line_and_exit_2(tmp_path: Path, name: str):
    text, reason = CASES[name]
    path = tmp_path / "payload-ctrl.toml"
    path.write_text(text, encoding="utf-8")
    before = path.read_bytes()
    args = [sys.executable, "-m", "payload_ctrl.cli", "run", "--config", str(path),
            "--mavlink", "udpin:127.0.0.1:0", "--board", "loop://", "--log", ""]  # fmt: skip
    done = subprocess.run(args, check=False, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(f"payload-ctrl run: error: {path}: ")
    assert reason in lines[0]
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["payload-ctrl.toml"]


def test_a_whole_dump_is_taken(tmp_path: Path):
    path = tmp_path / "payload-ctrl.toml"
    path.write_text(DUMP + "# my notes after the end\n", encoding="utf-8")
    assert load_config(path).arm.j1.zero_tick == 500.0


@settings(max_examples=100, derandomize=True, deadline=None)
@given(st.integers(0, len(DUMP) - 1))
def test_a_dump_cut_anywhere_is_refused_never_taken_as_another_config(tmp_path_factory, cut):
    path = tmp_path_factory.mktemp("cut") / "payload-ctrl.toml"
    path.write_bytes(DUMP.encode("utf-8")[:cut])
    try:
        config = load_config(path)
    except ConfigError:
        return
    assert config == load_config_text(DUMP)  # only the final newline was cut
