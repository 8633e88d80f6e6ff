"""``payload-ctrl solve`` and ``workspace`` as a user runs them: real processes, exit codes."""

import json
import subprocess
import sys
from pathlib import Path

import pytest


def run(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "payload_ctrl.cli", *args],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def test_solve_prints_the_table_and_the_choice():
    out = run("solve", "2", "0", "300", "--mm")
    assert out.returncode == 0, out.stderr
    assert "chosen: 1 (A+)" in out.stdout
    assert "joint 2 at 104.35 deg outside [0.0, 100.0]" in out.stdout
    assert "85.485" in out.stdout


def test_solve_json_document():
    out = run("solve", "0.002", "0", "0.3", "--json")
    assert out.returncode == 0
    doc = json.loads(out.stdout)
    assert doc["chosen"] == 1
    assert doc["target_m"] == [0.002, 0.0, 0.3]
    assert len(doc["candidates"]) == 4
    c = doc["candidates"][1]
    assert set(c) >= {"joints_rad", "branch", "valid", "reason", "phi_rad", "ee_m"}
    assert c["branch"] == "A+"
    assert c["valid"] is True
    assert [cand["valid"] for cand in doc["candidates"]] == [False, True, False, False]


def test_level_frame_with_roll_rotates_the_target():
    out = run("solve", "0", "0", "0.25", "--frame", "level", "--roll", "10", "--json")
    doc = json.loads(out.stdout)
    assert doc["given_m"] == [0.0, 0.0, 0.25]
    assert doc["target_m"][1] == pytest.approx(0.25 * 0.17364817766693033)


def test_no_valid_solution_exits_1():
    out = run("solve", "0.5", "0", "0")
    assert out.returncode == 1
    assert "out of reach" in out.stdout


@pytest.mark.parametrize(
    "args",
    [
        ("solve", "nan", "0", "0.2"),
        ("solve", "inf", "0", "0.2"),
        ("solve", "abc", "0", "0.2"),
        ("solve", "0", "0", "0.2", "--frame", "ned"),
        ("solve", "0", "0", "0.2", "--from", "1,2"),
        ("solve", "0", "0", "0.2", "--roll", "95"),
        ("solve", "0", "0"),
        ("solve", "--bogus"),
    ],
)
def test_bad_input_exits_2_with_one_line(args):
    out = run(*args)
    assert out.returncode == 2
    assert out.stdout == ""
    assert len(out.stderr.strip().splitlines()) == 1
    assert "Traceback" not in out.stderr


def test_stdin_stream_one_json_line_per_target():
    text = "# a comment\n0.002 0 0.3\n\n0.5 0 0\nnan 0 0\n0 0 0.25 20 0\n"
    out = run("solve", "--stdin", stdin=text)
    lines = [json.loads(line) for line in out.stdout.splitlines()]
    assert [d["line"] for d in lines] == [2, 4, 5, 6]
    assert lines[0]["chosen"] == 1
    assert lines[1]["chosen"] is None
    assert "error" in lines[2]
    assert lines[3]["chosen"] is not None
    assert out.returncode == 2


def test_stdin_stream_all_good_exits_0():
    out = run("solve", "--stdin", "--mm", stdin="2 0 300\n0 0 250\n")
    assert out.returncode == 0
    assert len(out.stdout.splitlines()) == 2


def test_workspace_plot_writes_a_png(tmp_path: Path):
    target = tmp_path / "ws.png"
    out = run("workspace", "--plot", str(target), "--step-mm", "10")
    assert out.returncode == 0, out.stderr
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_config_dump_loads_back_and_a_bad_file_names_the_key(tmp_path: Path):
    out = run("config", "--dump")
    assert out.returncode == 0
    dumped = tmp_path / "dumped.toml"
    dumped.write_text(out.stdout)
    again = run("config", "--dump", "--config", str(dumped))
    assert again.stdout == out.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text("[control]\ntilt_limit_deg = nan\n")
    refused = run("config", "--dump", "--config", str(bad))
    assert refused.returncode == 2
    assert refused.stdout == ""
    assert refused.stderr.startswith("error: control.tilt_limit_deg")


def test_solve_uses_the_work_region_of_the_config_file(tmp_path: Path):
    cfg = tmp_path / "narrow.toml"
    cfg.write_text(
        "[region]\n"
        "allowed = [{name = 'narrow', lo = [-0.13, -0.13, 0.0], hi = [0.13, 0.13, 0.3]}]\n"
    )
    assert run("solve", "0.14", "0", "0.2").returncode == 0
    out = run("solve", "0.14", "0", "0.2", "--config", str(cfg))
    assert out.returncode == 1
    assert "end-effector outside the allowed region" in out.stdout
