"""``payload-ctrl calibrate`` scripted against the emulated board (a pty) and the simulated
vehicle (loopback UDP), as real processes: a session saves, an armed vehicle is refused."""

from __future__ import annotations

import itertools
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mcu_emulator.ax12 import Addr
from mcu_emulator.board import BoardModel
from mcu_emulator.firmware import FirmwareConfig
from mcu_emulator.runner import EmulatedBoard
from payload_ctrl import cli
from payload_ctrl.config import dump_toml, load_config
from payload_ctrl.errors import ConfigError
from payload_ctrl.tools.calibrate import (
    calibrated_config,
    calibration_of,
    jog_torque_limit,
    probe_ticks,
    settle_band_ticks,
)
from payload_ctrl.tools.demo import free_udp_port, started

PY = sys.executable
PARK = FirmwareConfig.for_arm().park_ticks
SPEED_LIMITS = FirmwareConfig.for_arm().speed_limit_units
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


def test_each_joint_calibrated_at_the_zero_pose_saves_though_gravity_holds_it_off_its_goal(
    tmp_path: Path, config: Path
) -> None:
    """The documented session from the parking pose, a disarmed vehicle heard: link 2 jogged down
    to level, where gravity loads joint 2 the most and its horn settles ticks off its goal, then
    link 3 in line with it."""
    port = free_udp_port()
    vehicle = [PY, "-m", "sitl_scripts.vehicle", "--link", f"udpout:127.0.0.1:{port}"]
    with (
        started([PY, "-m", "mcu_emulator", "--start-parked"], tmp_path / "emu.log") as board,
        started(vehicle, tmp_path / "vehicle.log"),
    ):
        assert board.stdout is not None
        pty = board.stdout.readline().strip()
        joint2 = "-50\n" * 6 + "-2\n" * 3 + "set\ny\n"
        joint3 = "+50\n" * 6 + "set\ny\n"
        script = "set\ny\n" + joint2 + joint3
        out = calibrate(config, script, "--board", pty, "--mavlink", f"udpin:127.0.0.1:{port}")
    assert out.returncode == 0, out.stdout + out.stderr
    j1, j2, j3 = load_config(config).arm.joints
    band = settle_band_ticks(jog_torque_limit(30.0))
    assert (j1.zero_tick, j1.sign) == (512.0, 1)
    assert abs(j2.zero_tick - (PARK[1] - 306)) <= band and j2.sign == 1
    assert abs(j3.zero_tick - (PARK[2] + 300)) <= band and j3.sign == 1
    # a jog moves the goal, not the loaded horn's tick: -2 goes down 2, never up
    shown = [int(t) for t in re.findall(r"tick (\d+) > ", out.stdout)]
    small = shown[8:11]  # after -50 x 6: the three -2 jogs
    assert [b - a for a, b in itertools.pairwise(small)] == [-2, -2], shown
    assert f"joint 2: zero tick {j2.zero_tick:.0f}, sign +1" in out.stdout
    assert "saved to" in out.stdout


def test_a_jog_against_a_blocked_joint_stops_at_the_load_limit(
    tmp_path: Path, config: Path
) -> None:
    before = config.read_text()
    emulator = [PY, "-m", "mcu_emulator", "--start-parked", "--stall-servo", "2"]
    with started(emulator, tmp_path / "emu.log") as board:
        assert board.stdout is not None
        pty = board.stdout.readline().strip()
        out = calibrate(config, "skip\n+10\nquit\n", "--board", pty, "--no-autopilot")
    # the servo gives at most the jog's torque limit (40 %), not its full torque
    assert "Torque limited to 40% and speed to 5 rpm (the board's LIMIT)" in out.stdout
    assert "load 41 % > 30 %: stopped where it is" in out.stdout, out.stdout  # 409 per mille
    assert "stopped where it is (an end stop or a tight spot?)\n  tick 819 > " in out.stdout
    assert out.returncode == 2
    assert out.stderr.strip() == "payload-ctrl calibrate: error: quit: nothing saved"
    assert "Torque and speed limits lifted." in out.stdout  # also when the session is refused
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


def test_jogs_run_torque_and_speed_limited_and_the_limits_are_lifted_on_ctrl_c(
    config: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen: list[tuple[list[int], list[int]]] = []

    class Operator:
        """Jogs servo 1 by 10, notes the servos' registers, then presses Ctrl-C."""

        def __init__(self, board: EmulatedBoard) -> None:
            self.board = board
            self.lines = iter(["+10\n"])

        def readline(self) -> str:
            servos = self.board.model.servos
            seen.append(
                (
                    [s.get(Addr.TORQUE_LIMIT, 2) for s in servos],
                    [s.get(Addr.MOVING_SPEED, 2) for s in servos],
                )
            )
            line = next(self.lines, None)
            if line is None:
                raise KeyboardInterrupt
            return line

    with EmulatedBoard(model=BoardModel(start_ticks=PARK)) as board:
        time.sleep(0.3)
        monkeypatch.setattr(sys, "stdin", Operator(board))
        argv = ["calibrate", "--config", str(config), "--board", board.path, "--no-autopilot"]
        assert cli.main([*argv, "--joint", "1", "--speed-rpm", "2"]) == 130  # Ctrl-C
        time.sleep(0.1)
        after = [s.get(Addr.TORQUE_LIMIT, 2) for s in board.model.servos]
        speeds = [s.get(Addr.MOVING_SPEED, 2) for s in board.model.servos]
        moved = round(board.model.servos[0].position)
    # 2 rpm = 18 units, the torque limit 30 % + 10 = 409: the board wrote them before any jog
    assert seen[0] == ([409, 409, 409], [SPEED_LIMITS[0], SPEED_LIMITS[1], SPEED_LIMITS[2]])
    assert seen[1] == ([409, 409, 409], [18, 18, 18])  # the jog ran at the cap
    assert moved == PARK[0] + 10
    assert after == [1023, 1023, 1023]  # lifted on Ctrl-C
    assert speeds == [18, 18, 18]  # a servo keeps the speed of its last move; the cap is gone


def test_a_jog_ends_inside_the_compliance_band_the_torque_limit_leaves() -> None:
    # e-Manual defaults: margin 1 tick, slope 32 ticks to full torque, capped at Torque Limit
    assert settle_band_ticks(409) == 14  # calibrate's 40 %: 4 degrees
    assert settle_band_ticks(1023) == 33
    assert settle_band_ticks(205) == 8


def test_the_direction_probe_stays_inside_the_joints_travel() -> None:
    assert probe_ticks(512, (0, 1023)) == 20
    assert probe_ticks(519, (512, 853)) == 20  # joint 2 near level: its travel starts there
    assert probe_ticks(840, (512, 853)) == -20
    assert probe_ticks(850, (171, 853)) == -20


def test_the_torque_limit_follows_the_load_stop_and_never_drops_below_20_percent() -> None:
    assert jog_torque_limit(30.0) == 409
    assert jog_torque_limit(5.0) == 205
    assert jog_torque_limit(60.0) == 716


def test_a_board_reset_mid_session_stops_the_calibration_and_saves_nothing(
    config: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A reset forgets the LIMIT: jogs after it would run at full torque under a banner saying
    they are limited."""
    before = config.read_text()

    class Operator:
        """Jogs servo 1 by 10; then the board browns out, and the operator asks for another."""

        def __init__(self, board: EmulatedBoard) -> None:
            self.board = board
            self.lines = iter(["+10\n", "+10\n"])
            self.asked = 0

        def readline(self) -> str:
            self.asked += 1
            if self.asked == 2:
                self.board.brownout()
                time.sleep(0.3)  # the board boots (and parks) again
            line = next(self.lines, None)
            if line is None:
                raise KeyboardInterrupt  # the session went on past the reset
            return line

    with EmulatedBoard(model=BoardModel(start_ticks=PARK)) as board:
        time.sleep(0.3)
        monkeypatch.setattr(sys, "stdin", Operator(board))
        argv = ["calibrate", "--config", str(config), "--board", board.path, "--no-autopilot"]
        code = cli.main([*argv, "--joint", "1", "--speed-rpm", "2"])
        torque = [s.get(Addr.TORQUE_LIMIT, 2) for s in board.model.servos]
    printed = capsys.readouterr()
    assert code == 2, printed
    assert "the board reset" in printed.err + printed.out
    assert "The board's reset lifted the torque and speed limits." in printed.out
    assert torque == [1023, 1023, 1023]
    assert config.read_text() == before
