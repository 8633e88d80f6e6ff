"""``payload-ctrl calibrate`` scripted against the emulated board (a pty) and the simulated
vehicle (loopback UDP), as real processes: a session saves, an armed vehicle is refused."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from payload_ctrl import cli
from payload_ctrl.config import dump_toml, load_config
from payload_ctrl.errors import ConfigError
from payload_ctrl.tools.calibrate import calibrated_config, calibration_of
from payload_ctrl.tools.demo import free_udp_port, started

PY = sys.executable
SLOW = ("--speed-rpm", "5")


def calibrate(config: Path, script: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [PY, "-m", "payload_ctrl.cli", "calibrate", "--config", str(config), *SLOW, *args],
        input=script,
        capture_output=True,
        text=True,
        timeout=90,
        check=False,
    )


@pytest.fixture
def config(tmp_path: Path) -> Path:
    path = tmp_path / "payload-ctrl.toml"
    path.write_text(dump_toml(load_config(None)))
    return path


def test_a_scripted_session_saves_zero_ticks_and_directions(tmp_path: Path, config: Path) -> None:
    port = free_udp_port()
    vehicle = [PY, "-m", "sitl_scripts.vehicle", "--link", f"udpout:127.0.0.1:{port}"]
    with (
        started([PY, "-m", "mcu_emulator", "--start-parked"], tmp_path / "emu.log") as board,
        started(vehicle, tmp_path / "vehicle.log"),
    ):
        assert board.stdout is not None
        pty = board.stdout.readline().strip()
        # joint 1 as it is, servo forward is the joint's positive sense; joint 2 ten ticks up,
        # reversed; joint 3 jogged down and back a little, reversed
        script = "set\ny\n+10\nset\ny\n-30\n+5\nset\nn\n"
        out = calibrate(config, script, "--board", pty, "--mavlink", f"udpin:127.0.0.1:{port}")
    assert out.returncode == 0, out.stdout + out.stderr
    saved = load_config(config)
    j1, j2, j3 = saved.arm.joints
    # the zero tick is where the horn settled: within its compliance band of the jogged tick
    # (joints 2 and 3 carry the arm's weight; joint 1 none)
    assert (j1.zero_tick, j1.sign) == (512.0, 1)
    assert abs(j2.zero_tick - 829.0) <= 8 and j2.sign == -1
    assert abs(j3.zero_tick - 180.0) <= 8 and j3.sign == -1
    assert "saved to" in out.stdout
    assert f"joint 2: zero tick {j2.zero_tick:.0f}, sign -1" in out.stdout


def test_a_jog_against_a_blocked_joint_stops_at_the_load_limit(
    tmp_path: Path, config: Path
) -> None:
    before = config.read_text()
    emulator = [PY, "-m", "mcu_emulator", "--start-parked", "--stall-servo", "2"]
    with started(emulator, tmp_path / "emu.log") as board:
        assert board.stdout is not None
        pty = board.stdout.readline().strip()
        out = calibrate(config, "skip\n+10\nquit\n", "--board", pty, "--no-autopilot")
    assert "load 102 % > 30 %: stopped where it is" in out.stdout, out.stdout  # 1023 per mille
    assert "stopped where it is (an end stop or a tight spot?)\n  tick 819 > " in out.stdout
    assert out.returncode == 2
    assert out.stderr.strip() == "payload-ctrl calibrate: error: quit: nothing saved"
    assert config.read_text() == before


def test_an_armed_vehicle_is_refused_and_nothing_moves_or_is_saved(
    tmp_path: Path, config: Path
) -> None:
    before = config.read_text()
    port = free_udp_port()
    vehicle = [PY, "-m", "sitl_scripts.vehicle", "--armed", "--link", f"udpout:127.0.0.1:{port}"]
    with started(vehicle, tmp_path / "vehicle.log"):
        out = calibrate(
            config, "set\ny\n", "--board", "loop://", "--mavlink", f"udpin:127.0.0.1:{port}"
        )
    assert out.returncode == 2
    assert (
        out.stderr.strip() == "payload-ctrl calibrate: error: the vehicle is armed: disarm it first"
    )
    assert config.read_text() == before


def test_without_an_autopilot_heard_it_will_not_guess(
    config: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    url = f"udpin:127.0.0.1:{free_udp_port()}"
    argv = ["calibrate", "--config", str(config), "--board", "loop://", "--mavlink", url]
    assert cli.main([*argv, "--listen-s", "0.5"]) == 2
    err = capsys.readouterr().err
    assert "cannot tell whether the vehicle is armed (--no-autopilot" in err


def test_the_direction_follows_the_probe_and_the_answer() -> None:
    assert calibration_of(600, -20, turned_positive=True).sign == -1
    assert calibration_of(600, -20, turned_positive=False).sign == 1
    assert calibration_of(400, 20, turned_positive=True).sign == 1
    with pytest.raises(ValueError, match="must move"):
        calibration_of(400, 0, turned_positive=True)


def test_a_calibration_the_configuration_refuses_is_refused_whole() -> None:
    with pytest.raises(ConfigError, match="park_deg"):
        calibrated_config(load_config(None), {2: calibration_of(829, -20, False)})
