"""The firmware bench in a short run: the firmware's share in simulated time, and its controller,
board and servo bus still give MOVE samples at a random phase of the poll, with the p50, p99,
max and wire floor printed (a bench that no longer does fails here, not only when someone runs
``make bench``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]


def test_the_firmware_bench_measures_moves_beside_the_wire_floor():
    args = ["--samples", "4", "--kinds", "native", "--bauds", "115200", "--no-cycle"]
    done = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "bench_firmware.py"), *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    share, latency = (x for x in done.stdout.splitlines() if "native  115200" in x)
    assert "floor (wire)  3.60" in share and "(40 samples)" in share, share
    for figure in ("p50", "p99", "max", "floor (wire)  3.60", "4 samples, 0 lost"):
        assert figure in latency, latency
