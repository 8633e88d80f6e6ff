"""Every sub-command's bad inputs: exit status 2, nothing on stdout, one line on stderr that
names the flag and says why. Run in-process through ``cli.main`` (the console script's code)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from payload_ctrl import cli


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        status = cli.main(argv)
    except SystemExit as done:
        status = int(done.code or 0)
    out, err = capsys.readouterr()
    return status, out, err


@pytest.fixture
def files(tmp_path: Path) -> dict[str, str]:
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("[control]\ntilt_limit_deg = 95.0\n")
    bad_url = tmp_path / "bad-url.toml"
    bad_url.write_text('[mavlink]\nurl = "udpin:0.0.0.0:70000"\n')
    bad_board = tmp_path / "bad-board.toml"
    bad_board.write_text('[board]\nurl = "nope://x"\n')
    bad_log = tmp_path / "bad-log.toml"
    bad_log.write_text('[log]\ntlog_path = "/nonexistent/dir/x.tlog"\n')
    a_dir = tmp_path / "a-dir.png"
    a_dir.mkdir()
    a_file = tmp_path / "a-file"
    a_file.write_text("")
    rec = tmp_path / "rec"
    rec.with_suffix(".tlog").write_bytes(b"")
    return {
        "REC": str(rec),
        "BAD_TOML": str(bad_toml),
        "BAD_URL": str(bad_url),
        "BAD_BOARD": str(bad_board),
        "BAD_LOG": str(bad_log),
        "A_DIR_PNG": str(a_dir),
        "UNDER_FILE": str(a_file / "sub"),
    }


# (argv, what stderr must contain); {NAME} is replaced from the ``files`` fixture.
CASES: list[tuple[str, str]] = [
    # solve
    ("solve nan 0 0.2", "argument x: 'nan' is not a finite number"),
    ("solve 0 inf 0.2", "argument y: 'inf' is not a finite number"),
    ("solve 0 0 abc", "argument z: 'abc' is not a number"),
    ("solve 0 0", "needs X Y Z"),
    ("solve 0 0 0.2 --frame ned", "argument --frame: invalid choice: 'ned'"),
    ("solve 0 0 0.2 --roll 95", "argument --roll: 95 is outside -90 < value < 90 deg"),
    ("solve 0 0 0.2 --pitch nan", "argument --pitch: 'nan' is not a finite number"),
    ("solve 0 0 0.2 --from 1,2", "argument --from: '1,2' must be three numbers"),
    ("solve 0 0 0.2 --from 0,nan,0", "argument --from: '0,nan,0': 'nan' is not a finite"),
    ("solve 0.1 0 0.2 --from 0,500,0", "--from: joint 2 at 500 deg is outside its travel"),
    ("solve --stdin 0 0 0.2", "--stdin takes no X Y Z"),
    ("solve 0 0 0.2 --config /nonexistent.toml", "argument --config: no file"),
    ("solve 0 0 0.2 --config {BAD_TOML}", "control.tilt_limit_deg"),
    ("solve --bogus", "unrecognized arguments: --bogus"),
    # workspace
    ("workspace --plot /nonexistent/dir/ws.png", "argument --plot: no /nonexistent/dir"),
    ("workspace --plot x.txt", "argument --plot: 'x.txt': unsupported format '.txt'"),
    ("workspace --plot {A_DIR_PNG}", "is a directory"),
    ("workspace --plot ws.png --top-z nan", "argument --top-z: 'nan' is not a finite number"),
    ("workspace --plot ws.png --top-z 5", "argument --top-z: 5 is outside -1 <= value <= 1 m"),
    ("workspace --plot ws.png --step-mm 0.01", "argument --step-mm: 0.01 is outside 0.5"),
    ("workspace", "the following arguments are required: --plot"),
    # demo
    ("demo --target a,b,c", "argument --target: 'a,b,c': 'a' is not a number"),
    ("demo --target 0,500,0", "argument --target: '0,500,0': 500 is outside"),
    ("demo --target 0.1,0", "argument --target: '0.1,0' must be three numbers"),
    ("demo --out /proc/nope", "argument --out: cannot make a directory in /proc"),
    ("demo --out {UNDER_FILE}", "argument --out:"),
    ("demo --sway-deg nan", "argument --sway-deg: 'nan' is not a finite number"),
    ("demo --sway-deg -3", "argument --sway-deg: -3 is outside 0 <= value <= 45 deg"),
    ("demo --config /nonexistent.toml", "argument --config: no file"),
    # run
    ("run --mavlink udpin:0.0.0.0:99999", "argument --mavlink: 'udpin:0.0.0.0:99999': port"),
    ("run --mavlink udpout:127.0.0.1:0", "port 0 is outside 1..65535"),
    ("run --mavlink bogus:abc", "argument --mavlink: 'bogus:abc': unknown kind 'bogus'"),
    ("run --mavlink udpin:14550", "expected udpin:HOST:PORT"),
    ("run --mavlink /dev/ttyAMA0,fast", "argument --mavlink: '/dev/ttyAMA0,fast': baud"),
    ("run --mavlink /dev/ttyAMA0,9", "baud '9' is not a whole number within 1200..4000000"),
    ("run --board nope://x", "argument --board: 'nope://x': pyserial has no 'nope' URLs"),
    ("run --board ", "argument --board: '' is empty"),
    ("run --log /nonexistent/dir/x", "argument --log: cannot record at"),
    ("run --config {BAD_URL}", "mavlink.url: 'udpin:0.0.0.0:70000': port 70000"),
    ("run --config {BAD_BOARD} --mavlink udpin:127.0.0.1:0", "board.url: 'nope://x'"),
    ("run --config {BAD_LOG} --mavlink udpin:127.0.0.1:0 --board loop://", "log.tlog_path:"),
    # check
    ("check --listen-s nan", "argument --listen-s: 'nan' is not a finite number"),
    ("check --listen-s 600", "argument --listen-s: 600 is outside 0.5 <= value <= 60 s"),
    ("check --board-timeout-s 0", "argument --board-timeout-s: 0 is outside"),
    ("check --board nope://x", "argument --board: 'nope://x': pyserial has no 'nope' URLs"),
    ("check --mavlink tcp:host", "argument --mavlink: 'tcp:host': expected tcp:HOST:PORT"),
    # calibrate
    ("calibrate --no-autopilot", "--config FILE is needed to save into"),
    ("calibrate --joint 4", "argument --joint: invalid choice: 4"),
    ("calibrate --speed-rpm 50", "argument --speed-rpm: 50 is outside 0.111 <= value <= 5 rpm"),
    ("calibrate --max-load-pct nan", "argument --max-load-pct: 'nan' is not a finite number"),
    # replay
    ("replay /nonexistent/rec", "argument stem: no recording at /nonexistent/rec.tlog"),
    ("replay", "the following arguments are required: stem"),
    ("replay {REC} --jobs -1", "argument --jobs: -1 is outside"),
    ("replay {REC} --jobs 1.5", "argument --jobs: 1.5 is not a whole number"),
    ("replay {REC} --targets /nonexistent.csv", "argument --targets: no file"),
    ("replay {REC} --out /proc/nope", "argument --out: cannot make a directory in /proc"),
    # config
    ("config --dump --config /nonexistent.toml", "argument --config: no file"),
    ("config --dump --config {BAD_TOML}", "control.tilt_limit_deg"),
    ("config", "the following arguments are required: --dump"),
    ("config --dump --config {BAD_LOG}", "log.tlog_path: cannot record at"),  # as run refuses it
    # teleop (the checks come before any terminal or link is opened)
    ("teleop --mavlink garbage::", "argument --mavlink: 'garbage::': unknown kind 'garbage'"),
    ("teleop --mavlink udpin:0.0.0.0:99999", "argument --mavlink: 'udpin:0.0.0.0:99999': port"),
    ("teleop --mavlink udpin:127.0.0.1:0 --sysid 999", "argument --sysid: '999' is not an id"),
    ("teleop --mavlink udpin:127.0.0.1:0 --sysid \u00b2", "argument --sysid: '\u00b2' is not an"),
    ("teleop --mavlink udpin:127.0.0.1:0 --target 1/0", "argument --target: '1/0'"),
    ("teleop --mavlink udpin:127.0.0.1:0", "standard input is not a terminal: teleop is a"),
    # a long option only by its whole name: --rol is not --roll
    ("solve 0.1 0 0.2 --rol 5", "unrecognized arguments: --rol 5"),
    ("calibrate --no-auto", "unrecognized arguments: --no-auto"),
    # the command itself
    ("", "the following arguments are required: command"),
    ("fly", "argument command: invalid choice: 'fly'"),
]


@pytest.mark.parametrize(("line", "expected"), CASES, ids=[c[0] or "(none)" for c in CASES])
def test_bad_input_exits_2_with_one_line_naming_it(
    line: str,
    expected: str,
    files: dict[str, str],
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)
    argv = [part.format(**files) for part in line.split(" ")] if line else []
    if line.endswith(" "):  # an empty value
        argv[-1] = ""
    before = sorted(tmp_path.rglob("*"))
    status, out, err = run_cli(argv, capsys)
    assert status == 2, (out, err)
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and "internal error" not in err
    assert re.search(r"error: ", lines[0])
    assert expected.format(**files) in lines[0], lines[0]
    assert sorted(tmp_path.rglob("*")) == before, "bad input changed files"


# The outside programs' command lines, in-process through their ``main``: (argv, what stderr's one
# line must contain). Each is refused before a link is opened.
SCRIPT_CASES: list[tuple[str, str]] = [
    ("ground_station --link garbage::", "argument --link: 'garbage::': unknown kind 'garbage'"),
    ("ground_station --link udpin:0.0.0.0:99999", "port 99999 is outside 0..65535"),
    ("ground_station --link udpin:127.0.0.1:0 --target nan,0,0.2", "argument --target: 'nan,0"),
    ("ground_station --link udpin:127.0.0.1:0 --target 0.1,0", "must be three numbers"),
    ("ground_station --link udpin:127.0.0.1:0 --arm-wait-s 0", "argument --arm-wait-s: 0 is"),
    ("ground_station --link udpin:127.0.0.1:0 --summary /nonexistent/s.json", "--summary: no"),
    ("ground_station --link udpin:127.0.0.1:0 --targ 0,0,0.2", "unrecognized arguments: --targ"),
    ("capture_mission --link udpin:127.0.0.1:0 --autopilot px4 --heading nan", "argument"
     " --heading: 'nan' is not a finite number"),
    ("capture_mission --link udpin:127.0.0.1:0 --autopilot px4 --heading 1e9", "--heading: 1e9"
     " is outside -360 <= value <= 360 deg"),
    ("capture_mission --link udpin:127.0.0.1:0 --autopilot px4 --object 6", "argument --object:"
     " '6' must be two numbers north,east in metres"),
    ("capture_mission --link udpin:127.0.0.1:0 --autopilot px4 --drop 0,inf", "argument --drop:"),
    ("capture_mission --link udpin:127.0.0.1:0 --autopilot px4 --sysid 999", "argument --sysid:"
     " '999' is not a system id of 1-255"),
    ("capture_mission --link udpin:127.0.0.1:0 --autopilot px4 --timeout -1", "--timeout: -1"),
    ("capture_mission --link udp --autopilot px4", "argument --link: udp: could not open"),
    ("capture_mission --link udpin:127.0.0.1:0 --autop px4", "arguments are required: --autopilot"),
    ("capture_mission --autopilot px4", "arguments are required: --link (unless --plan-out)"),
]  # fmt: skip


@pytest.mark.parametrize(("line", "expected"), SCRIPT_CASES, ids=[c[0] for c in SCRIPT_CASES])
def test_an_outside_programs_bad_input_exits_2_with_one_line_naming_it(
    line: str, expected: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from sitl_scripts import capture_mission, ground_station

    program, *argv = line.split(" ")
    main = {"ground_station": ground_station.main, "capture_mission": capture_mission.main}
    with pytest.raises(SystemExit) as done:
        main[program](argv)
    out, err = capsys.readouterr()
    assert done.value.code == 2, (out, err)
    assert out == ""
    assert len(err.strip().splitlines()) == 1, err
    assert f"python -m sitl_scripts.{program}: error: " in err
    assert expected in err, err


def run_program(*argv: str) -> subprocess.CompletedProcess[str]:
    """``python ARGV`` as a real process, no standard input, its output captured."""
    return subprocess.run(
        [sys.executable, *argv],
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )


def test_the_ground_station_without_an_arm_says_so_and_exits_1(tmp_path: Path) -> None:
    """Before: a TimeoutError traceback after 15 s (unless --summary)."""
    summary = tmp_path / "summary.json"
    argv = ["--link", "udpin:127.0.0.1:0", "--arm-wait-s", "0.5", "--summary", str(summary)]
    done = run_program("-m", "sitl_scripts.ground_station", *argv)
    why = "no arm heartbeat (MAV_TYPE_GRIPPER) heard"
    assert done.returncode == 1, done
    assert done.stderr == f"ground station: {why}\n"
    assert json.loads(summary.read_text())["timed_out"] == why


def test_teleop_without_a_terminal_exits_2_before_opening_anything() -> None:
    """Before: prompt_toolkit's "Input is not a terminal" warning, then an EOFError, exit 3."""
    done = run_program("-m", "payload_ctrl.cli", "teleop", "--mavlink", "udpin:127.0.0.1:0")
    assert done.returncode == 2, done
    assert done.stdout == ""
    assert done.stderr.startswith("payload-ctrl teleop: error: standard input is not a terminal")
    assert len(done.stderr.splitlines()) == 1, done.stderr


def test_no_command_line_of_the_project_takes_an_abbreviated_option() -> None:
    """Every parser is ``payload_ctrl.tools.args.Parser`` or says ``allow_abbrev=False`` (a
    module under that layer cannot import it): ``--rol 5`` is never ``--roll 5``."""
    import ast

    root = Path(__file__).resolve().parents[2]
    loose = []
    for folder in ("payload_ctrl", "sitl_scripts", "mcu_emulator", "mavlink_defs", "bench"):
        for path in sorted((root / folder).rglob("*.py")):
            text = path.read_text(encoding="utf-8")
            if "ArgumentParser(" not in text:
                continue
            for node in ast.walk(ast.parse(text)):
                if not isinstance(node, ast.Call) or not isinstance(node.func, ast.Attribute):
                    continue
                if node.func.attr != "ArgumentParser":
                    continue
                off = any(
                    k.arg == "allow_abbrev"
                    and isinstance(k.value, ast.Constant)
                    and k.value.value is False
                    for k in node.keywords
                )
                if not off:
                    loose.append(f"{path.relative_to(root)}:{node.lineno}")
    assert loose == []
