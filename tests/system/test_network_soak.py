"""Two arms and two ground stations (one hostile) on one network, over a 20 % lossy radio: the
operator's teleop drives arm A only, nothing moves unrequested (tests/system/network.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.system.network import soak

pytestmark = pytest.mark.slow


def test_two_arms_and_a_hostile_station_no_misdirected_command_no_unrequested_motion(
    tmp_path: Path,
):
    verdict = soak(tmp_path, duration_s=30.0, seed=3, drop=0.2)
    print("\n".join(verdict.lines()))
    assert verdict.misdirected == 0
    assert verdict.unrequested_motions == {"A": [], "B": []}
    assert verdict.unrequested_magnet == {"A": 0, "B": 0}
    assert verdict.region_violations == {"A": 0, "B": 0}
    assert verdict.stops_unanswered == 0
    assert verdict.hostile_accepted_by_a == 0
    assert verdict.alive
    assert verdict.jogs_done >= 8, "teleop kept jogging through the losses"
    assert verdict.hostile_moves_done >= 2, "arm B worked for its own station"
    assert verdict.stops >= 2
