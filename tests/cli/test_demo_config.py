"""``payload-ctrl demo --config FILE`` runs the controller with that configuration."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def test_the_demo_controller_takes_the_configuration(tmp_path: Path) -> None:
    config = tmp_path / "strict.toml"
    config.write_text("[control]\ntilt_limit_deg = 2.0\n")  # the demo vehicle sways 4 deg
    argv = ["demo", "--config", str(config), "--out", str(tmp_path / "out")]
    out = subprocess.run(
        [sys.executable, "-m", "payload_ctrl.cli", *argv],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 1, out.stdout + out.stderr
    assert "MOVE: vehicle tilt" in out.stdout and "> 2.0 deg" in out.stdout
    assert "capture cycle FAILED" in out.stdout
