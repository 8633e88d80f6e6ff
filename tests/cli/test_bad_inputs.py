"""Every sub-command's bad inputs: exit status 2, nothing on stdout, one line on stderr that
names the flag and says why. Run in-process through ``cli.main`` (the console script's code)."""

from __future__ import annotations

import re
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
