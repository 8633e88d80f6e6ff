"""``payload-ctrl replay`` hands the replay to the compiled copy before its heavy imports: the
parent never loads the generated dialect (about a second of CPU) that the child loads again."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from payload_ctrl.tools import native
from sitl_scripts.sim_flight import record_flight

pytestmark = pytest.mark.slow
HEAVY = ("mavlink_defs.generated.payload_ctrl", "pymavlink.dialects", "payload_ctrl.app.replay")


def test_the_parent_hands_off_before_it_imports_the_dialect(tmp_path: Path) -> None:
    if native.status() != "fresh":
        assert native.build(), "mypyc could not build the copy"
    stem = record_flight(tmp_path / "flight", 20.0, move_period_s=10.0)
    env = {k: v for k, v in os.environ.items() if k not in (native.ENV_CHILD, native.ENV_SWITCH)}
    argv = [sys.executable, "-X", "importtime", "-m", "payload_ctrl.cli", "replay", str(stem)]
    done = subprocess.run(
        [*argv, "--json"], env=env, capture_output=True, text=True, check=False, timeout=120
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout)["same"]
    assert "the compiled copy" in done.stderr  # the child said so
    imported = [line.rpartition("|")[2].strip() for line in done.stderr.splitlines()]
    parent = [m for m in imported if m.startswith(HEAVY)]  # -X importtime is the parent's only
    assert parent == [], parent
