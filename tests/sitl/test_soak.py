"""A short seeded run of the accelerated flight soak (the hour-long one is bench/soak_flight.py):
the whole process with captures and random faults, judged by the board's truth."""

from __future__ import annotations

from pathlib import Path

import pytest

from sitl_scripts.soak import Soak

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("seed", [1, 4])
def test_a_faulty_flight_keeps_every_safety_rule(tmp_path: Path, seed: int):
    verdict = Soak(150.0, seed, tmp_path).run()
    assert verdict.ok, verdict
    assert sum(verdict.faults.values()) >= 2  # faults did strike
    assert verdict.captures >= 3
    assert (
        verdict.magnet_changes >= verdict.captures
    )  # a release after a refused grab changes nothing
    assert verdict.results.get(0, 0) > verdict.requests // 2
