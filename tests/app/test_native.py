"""The compiled copy for replays (payload_ctrl/tools/native.py): used only while it is the
sources' build, and it replays a flight to the very summary the sources give."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from payload_ctrl.tools import native
from sitl_scripts.sim_flight import record_flight


def test_without_a_copy_a_replay_runs_the_sources_and_says_nothing(tmp_path: Path):
    assert native.status(tmp_path) == "none"
    assert native.choose(tmp_path) == (False, "")


def test_a_copy_of_other_sources_is_not_used_and_the_replay_says_why(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    monkeypatch.delenv(native.ENV_SWITCH, raising=False)
    monkeypatch.delenv(native.ENV_CHILD, raising=False)
    built = native.source_digest()
    built["payload_ctrl/core/controller.py"] = "0" * 64  # edited since the build
    (tmp_path / native.MANIFEST).write_text(json.dumps(built))
    use, why = native.choose(tmp_path)
    assert not use
    assert "out of date: payload_ctrl/core/controller.py changed since the build" in why
    assert "make native" in why
    built = native.source_digest()
    built["python"] = ".cpython-39-x86_64-linux-gnu.so"
    (tmp_path / native.MANIFEST).write_text(json.dumps(built))
    assert native.choose(tmp_path) == (
        False,
        "the compiled copy is not used, built for another Python"
        " (.cpython-39-x86_64-linux-gnu.so): `make native` rebuilds it",
    )
    (tmp_path / native.MANIFEST).write_text(json.dumps(native.source_digest()))
    assert native.choose(tmp_path) == (True, "")  # the sources' build
    monkeypatch.setenv(native.ENV_SWITCH, "0")
    assert native.choose(tmp_path) == (False, "")  # switched off
    monkeypatch.setenv(native.ENV_SWITCH, "1")
    monkeypatch.setenv(native.ENV_CHILD, "1")
    assert native.choose(tmp_path) == (False, "")  # already in it


@pytest.mark.slow
def test_the_compiled_copy_replays_a_flight_to_the_summary_the_sources_give(tmp_path: Path):
    if native.status() != "fresh":
        assert native.build(), "mypyc could not build the copy"
    assert native.status() == "fresh"
    stem = record_flight(tmp_path / "flight", 45.0, move_period_s=20.0)

    def replay(switch: str, *flags: str) -> subprocess.CompletedProcess[str]:
        env = {k: v for k, v in os.environ.items() if k != native.ENV_CHILD}
        env[native.ENV_SWITCH] = switch
        return subprocess.run(
            [sys.executable, "-m", "payload_ctrl.cli", "replay", str(stem), "--json", *flags],
            env=env,
            capture_output=True,
            text=True,
            check=False,
            timeout=120,
        )

    for flags in ((), ("--emulate-board",)):  # the recorded board, and the emulated one
        compiled, pure = replay("1", *flags), replay("0", *flags)
        assert (compiled.returncode, pure.returncode) == (0, 0), compiled.stderr + pure.stderr
        summary = json.loads(compiled.stdout)
        assert summary == json.loads(pure.stdout)
        assert summary["same"] and summary["board_commands"]["reproduced"] >= 2
        assert summary["emulated_board"] is bool(flags)
        assert "the compiled copy" in compiled.stderr
        assert "compiled" not in pure.stderr
