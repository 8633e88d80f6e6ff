"""The end-to-end bench in a short run: its board, autopilot and ground station still bring the
real controller to PARKED and get moves measured (a bench that no longer does fails here, not
only when someone runs ``make bench``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]


def test_the_end_to_end_bench_parks_the_arm_and_measures_moves():
    done = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "bench_e2e.py"), "--samples", "3", "--window", "0.5"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "moves ACCEPTED" in done.stdout and "latency p50" in done.stdout


def test_the_capture_bench_prints_its_seeds_and_a_row_for_both_approaches():
    done = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "bench_capture.py"), "--rows", "6",
         "--missions", "1", "--base", "3"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    out = done.stdout
    assert "seeds 3..3 (--base 3)" in out and "wind 0" in out
    assert "this controller: success" in out and "thesis:          success" in out
    assert "restarts 0" in out
    bad = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "bench_capture.py"), "--rows", "99"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert bad.returncode == 2 and "rows are 0.." in bad.stderr
