"""The end-to-end bench in a short run: its board, autopilot and ground station still bring the
real controller to PARKED and get moves measured (a bench that no longer does fails here, not
only when someone runs ``make bench``)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]


def run_bench(script: str, *argv: str) -> subprocess.CompletedProcess[str]:
    """``bench/<script>`` with ``argv``, from the project root; asserts it exited 0."""
    done = subprocess.run(
        [sys.executable, str(ROOT / "bench" / script), *argv],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        cwd=ROOT,  # as make bench runs it: no PYTHONPATH, the script finds the tree itself
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return done


def test_the_end_to_end_bench_parks_the_arm_and_measures_moves():
    done = run_bench("bench_e2e.py", "--samples", "3", "--window", "0.5")
    assert "moves ACCEPTED" in done.stdout
    # the figures are ratios to the floors measured in the same run
    assert re.search(r"latency p50 +\d+\.\d+x the relay floor", done.stdout), done.stdout
    assert re.search(r"CPU +\d+\.\d+x the bare listener floor", done.stdout), done.stdout


def test_the_replay_bench_times_the_whole_command_against_its_floor():
    argv = ["--minutes", "0.4", "--short-minutes", "0.2", "--rounds", "1", "--no-native"]
    done = run_bench("bench_replay.py", *argv)
    whole = re.findall(
        r"payload-ctrl replay, sources +\d+\.\d+ s CPU +rate (\d+\.\d+)x", done.stdout
    )
    assert len(whole) == 2, done.stdout  # the short and the long flight
    assert "floor, a mavutil reader" in done.stdout


def test_the_hold_bench_prints_the_envelope_with_its_bound():
    done = run_bench("bench_hold.py", "--short")
    assert "x the bound (goal <= 1.5)" in done.stdout and "worst from the ready pose" in done.stdout


def test_the_capture_bench_prints_its_seeds_and_a_row_for_both_approaches():
    done = run_bench("bench_capture.py", "--rows", "6", "--missions", "1", "--base", "3")
    out = done.stdout
    assert "seeds 3..3 (--base 3)" in out and "wind 0" in out
    assert "this controller: success" in out and "thesis:          success" in out
    assert "restarts 0" in out and re.search(r"done beside \d+", out), out
    bad = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "bench_capture.py"), "--rows", "99"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert bad.returncode == 2 and "rows are 0.." in bad.stderr


def test_the_grab_timing_bench_judges_the_first_grab_and_the_estimate():
    done = run_bench("bench_grab_timing.py", "--row", "6", "--missions", "1", "--base", "3")
    out = done.stdout
    assert "seeds 3..3 (--base 3), row 6:" in out and "wind 0" in out
    assert re.search(r"first grab by the controller's rule: +\d+\.\d % \([01] of 1; \d beside", out)
    assert re.search(r"judged at one look \(the first STATUS with the magnet ON\): +\d+\.\d %", out)
    # the estimate against the truth: every moment is in one band
    assert re.search(r"  0\.99-1\.00 +\d+\.\d % of \d+", out), out


def test_the_deck_track_bench_prints_both_predictions_per_axis():
    done = run_bench("bench_deck_track.py", "--seas", "1", "--base", "4")
    out = done.stdout
    assert "seas 4..4 (--base 4)" in out, out
    for name in ("model set", "constant velocity"):
        assert re.search(name + r" +north +\d+\.\d mm \(x\d+\.\d\d\)", out), out
    assert re.search(r"down: the model set.s error \d+\.\d\dx", out), out
    assert re.search(r"99th percentile of the error, \d+\.\d\d stated", out), out


def test_the_search_bench_sees_more_drifting_objects_with_the_spiral():
    done = run_bench("bench_search.py", "--objects", "1000", "--speed", "0.5")
    unseen = dict(re.findall(r"(expanding square|spiral) +never saw +(\d+\.\d+) %", done.stdout))
    assert set(unseen) == {"expanding square", "spiral"}, done.stdout
    assert float(unseen["spiral"]) < float(unseen["expanding square"]), done.stdout
