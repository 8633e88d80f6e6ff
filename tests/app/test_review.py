"""Flight review: a simulated flight replays with the same decisions and gives its review (CSV,
pictures, one HTML page that a browser shows); an autopilot's log with a targets file gives a
plausible arm trace; a folder of flights gives one table."""

from __future__ import annotations

import csv
import math
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.replay import ReplayOptions, replay
from payload_ctrl.app.review import ReviewCollector, write_review
from payload_ctrl.app.targets import load_targets
from payload_ctrl.cli import main
from payload_ctrl.config import default_config
from payload_ctrl.errors import InvalidInputError
from sitl_scripts.sim_flight import record_flight
from tests.settings import recorder


@pytest.fixture(scope="module")
def sim_flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """45 s of simulated flight (seeded): two moves, a grab and a release."""
    return record_flight(tmp_path_factory.mktemp("sim") / "flight", 45.0, move_period_s=20.0)


def test_a_simulated_flight_replays_with_the_same_decisions(sim_flight: Path):
    result = replay(sim_flight, default_config())
    assert result.first_divergence is None
    assert result.board["recorded"] == result.board["matched"] >= 2
    assert result.answers["recorded"] == result.answers["matched"] >= 2


def test_the_review_holds_the_csv_the_pictures_and_one_page(sim_flight: Path, tmp_path: Path):
    collector = ReviewCollector(default_config())
    result = replay(sim_flight, default_config(), ReplayOptions(listeners=[collector]))
    page = write_review(tmp_path, sim_flight, collector, result)
    rows = list(csv.DictReader((tmp_path / "arm_state.csv").open()))
    assert 440 <= len(rows) <= 460  # 10 Hz for 45 s
    assert {r["arm_state"] for r in rows} >= {"PARKED", "MOVING"}
    for name in ("timeline.png", "attitude.png", "poses.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    html = page.read_text()
    assert html.count("data:image/png;base64,") == 3 and "same decisions as recorded" in html
    summary = (tmp_path / "summary.txt").read_text()
    assert "captures / releases: 2 / 1" in summary and "worst tilt" in summary


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def test_the_html_page_shows_its_plots_in_a_browser(sim_flight: Path, tmp_path: Path):
    browser = _chromium()
    if browser is None:
        pytest.skip("no chromium (make .venv/.installed installs Debian's)")
    assert main(["replay", str(sim_flight), "--out", str(tmp_path / "review"), "--quiet"]) == 0
    page = tmp_path / "review" / "index.html"
    profile = tempfile.mkdtemp()
    try:
        dom = subprocess.run(
            [
                browser,
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--no-first-run",
                f"--user-data-dir={profile}",
                "--virtual-time-budget=5000",
                "--dump-dom",
                page.as_uri(),
            ],
            capture_output=True,
            text=True,
            timeout=120,
            check=True,
        ).stdout
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    # the page's own script counts the pictures the browser decoded (natural size > 0)
    assert 'data-shown="3"' in dom, dom[:500]


def _autopilot_log(stem: Path, seconds: float) -> None:
    """An autopilot's own .tlog (heartbeat, attitude at 50 Hz), as MAVProxy would record it."""
    ap = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    rec = recorder(stem)
    t0 = 1_700_000_000.0
    for k in range(int(seconds * 50)):
        t = k / 50
        if k % 50 == 0:
            rec.mavlink(t0 + t, dialect.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(ap))
        roll = math.radians(2.0) * math.sin(t)
        msg = dialect.MAVLink_attitude_message(int(t * 1000), roll, 0.0, 0.0, 0.0, 0.0, 0.0)
        rec.mavlink(t0 + t, msg.pack(ap))
    rec.close()
    stem.with_suffix(".board").unlink()


def test_an_autopilot_log_with_a_targets_file_gives_a_plausible_arm_trace(tmp_path: Path):
    stem = tmp_path / "autopilot"
    _autopilot_log(stem, 9.0)
    targets = tmp_path / "targets.csv"
    targets.write_text("time_s,x,y,z,frame,magnet\n3.0,0.10,0.0,0.25,level,grab\n")
    out = tmp_path / "review"
    assert main(["replay", str(stem), "--targets", str(targets), "--out", str(out)]) == 0
    rows = list(csv.DictReader((out / "arm_state.csv").open()))
    assert rows[0]["arm_state"] in ("BOOTING", "PARKED")
    last = rows[-1]
    end = (float(last["x_m"]), float(last["y_m"]), float(last["z_m"]))
    # the level-frame target seen from the (slightly rolled) body: within a few cm
    assert math.dist(end, (0.10, 0.0, 0.25)) < 0.03, end
    assert last["magnet"] in ("MAGNETISING", "ON")
    assert "what-if" in (out / "summary.txt").read_text()


def test_a_bad_targets_file_names_its_line(tmp_path: Path):
    bad = tmp_path / "t.csv"
    bad.write_text("time_s,x,y,z,frame\n1,0.1,0,0.2,level\n2,0.1,zero,0.2,level\n")
    with pytest.raises(InvalidInputError, match="line 3: y = 'zero' is not a number"):
        load_targets(bad)
    bad_json = tmp_path / "t.json"
    bad_json.write_text('[{"time_s": 1, "x": 0.1, "y": 0, "z": 0.2, "frame": "sideways"}]')
    with pytest.raises(InvalidInputError, match="target 0: frame 'sideways'"):
        load_targets(bad_json)


def test_a_folder_of_flights_gives_one_table_and_names_the_unreadable(
    sim_flight: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    fleet = tmp_path / "fleet"
    fleet.mkdir()
    for name in ("a", "b"):
        for suffix in (".tlog", ".board"):
            shutil.copy(sim_flight.with_suffix(suffix), (fleet / name).with_suffix(suffix))
    (fleet / "c.tlog").write_bytes(b"not a log at all, just text\n" * 10)
    (fleet / "c.board").write_bytes(b"")
    assert main(["replay", str(fleet), "--jobs", "2", "--out", str(tmp_path / "out")]) == 2
    out = capsys.readouterr().out
    assert "a  " in out or "/a " in out
    table = list(csv.DictReader((tmp_path / "out" / "fleet.csv").open()))
    verdicts = {Path(r["flight"]).name: r["verdict"] for r in table}
    assert verdicts == {"a": "same", "b": "same", "c": "unreadable"}
    assert "not a .tlog file" in next(r["error"] for r in table if r["verdict"] == "unreadable")
    assert (tmp_path / "out" / "a" / "index.html").is_file()


def test_the_demo_plot_draws_a_recording_and_titles_a_failed_run_as_failed(
    sim_flight: Path, tmp_path: Path
):
    from payload_ctrl.tools.demo import plot_run, run_title
    from sitl_scripts.ground_station import Event

    timeline = [Event(2.0, "command", {"name": "take control"}), Event(2.1, "ack", {})]
    png = tmp_path / "demo.png"
    plot_run(sim_flight.with_suffix(".tlog"), png, timeline, 1_700_000_000.0, False, "lift")
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert (
        run_title(False, "lift: FAILED") == "payload-ctrl demo: capture cycle FAILED - lift: FAILED"
    )
    assert "FAILED" not in run_title(True)


def _stderr_of_replay(args: list[str], terminal: bool) -> str:
    """Run ``payload-ctrl replay`` with its stderr on a pseudo-terminal (or a pipe)."""
    import fcntl
    import os
    import pty
    import struct
    import sys
    import termios

    command = [sys.executable, "-m", "payload_ctrl.cli", "replay", *args]
    if not terminal:
        return subprocess.run(
            command, check=True, capture_output=True, text=True, timeout=120
        ).stderr
    master, slave = pty.openpty()
    # a terminal of 100 x 30 (a fresh pty has no size, and a bar of width 0 shows nothing)
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=slave)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    proc.wait(timeout=120)
    os.close(master)
    return b"".join(chunks).decode(errors="replace")


def test_the_progress_bar_shows_on_a_terminal_only_and_not_with_quiet(sim_flight: Path):
    shown = _stderr_of_replay([str(sim_flight)], terminal=True)
    assert "flight" in shown and "%" in shown, shown
    assert "%" not in _stderr_of_replay([str(sim_flight), "--quiet"], terminal=True)
    assert "%" not in _stderr_of_replay([str(sim_flight)], terminal=False)
