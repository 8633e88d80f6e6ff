"""``payload-ctrl demo --config FILE`` runs the controller with that configuration."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path


def test_the_demo_controller_takes_the_configuration(tmp_path: Path) -> None:
    """A 2 deg tilt limit against a vehicle swaying 10 deg in roll: a request of the cycle is
    refused for the tilt and the cycle fails. Which request depends on where the sway is when
    it comes (the roll passes under 2 deg an eighth of the time: under a loaded CPU the first
    move once came there and was taken), so any of them may carry the refusal."""
    config = tmp_path / "strict.toml"
    config.write_text("[control]\ntilt_limit_deg = 2.0\n")
    argv = ["demo", "--config", str(config), "--sway-deg", "10", "--out", str(tmp_path / "out")]
    out = subprocess.run(
        [sys.executable, "-m", "payload_ctrl.cli", *argv],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 1, out.stdout + out.stderr
    assert re.search(r"[A-Z]+: vehicle tilt \d+\.\d deg > 2\.0 deg", out.stdout), out.stdout
    assert "capture cycle FAILED" in out.stdout
