"""The end-to-end bench in a short run: its board, autopilot and ground station still bring the
real controller to PARKED and get moves measured (a bench that no longer does fails here, not
only when someone runs ``make bench``)."""

from __future__ import annotations

import os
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


def test_the_hold_bench_prints_the_envelope_with_its_bound():
    done = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "bench_hold.py"), "--short"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "x the bound (goal <= 1.5)" in done.stdout and "worst from the ready pose" in done.stdout
