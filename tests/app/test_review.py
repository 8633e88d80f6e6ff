"""Flight review: a simulated flight replays with the same decisions and gives its review (CSV,
pictures, one HTML page that a browser shows); an autopilot's log with a targets file gives a
plausible arm trace; a folder of flights gives one table."""

from __future__ import annotations

import csv
import math
import re
import shutil
import subprocess
import tempfile
from html import unescape
from pathlib import Path

import pytest

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.replay import ReplayOptions, replay
from payload_ctrl.app.review import ReviewCollector, write_review
from payload_ctrl.app.targets import load_targets
from payload_ctrl.cli import main
from payload_ctrl.config import default_config
from payload_ctrl.core.grab import GRAB_CAPTURE_RADIUS_M
from payload_ctrl.errors import InvalidInputError
from sitl_scripts.sim_flight import record_flight
from tests.app import mission_flight
from tests.app.mission_flight import record_mission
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


def test_the_review_holds_the_csv_and_one_self_contained_page(sim_flight: Path, tmp_path: Path):
    collector = ReviewCollector(default_config())
    result = replay(sim_flight, default_config(), ReplayOptions(listeners=[collector]))
    page = write_review(tmp_path / "review", sim_flight, collector, result)
    rows = list(csv.DictReader((tmp_path / "review" / "arm_state.csv").open()))
    assert 440 <= len(rows) <= 460  # 10 Hz for 45 s
    assert {r["arm_state"] for r in rows} >= {"PARKED", "MOVING"}
    html = page.read_text()
    assert "same decisions as recorded" in html
    # one file: plotly.js inlined once, nothing fetched; the CSV linked beside it, relative
    assert html.count("<script src") == 0 and "cdn" not in html.lower().split("</script>")[-1]
    assert html.count("Plotly.newPlot") == 3
    assert 'href="arm_state.csv"' in html and str(tmp_path) not in html
    summary = (tmp_path / "review" / "summary.txt").read_text()
    assert "captures / releases: 2 / 1" in summary and "worst tilt" in summary


@pytest.fixture(scope="module")
def mission_review(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A capture mission (``mission_flight``) replayed and reviewed: its page."""
    stem = record_mission(tmp_path_factory.mktemp("mission") / "flight")
    collector = ReviewCollector(default_config())
    result = replay(stem, default_config(), ReplayOptions(listeners=[collector]))
    assert result.same
    return write_review(stem.parent / "review", stem, collector, result)


def _table(html: str, table_id: str) -> list[list[str]]:
    """The cells of the page's table ``table_id``, row by row (unescaped)."""
    body = html.split(f"id='{table_id}'>", 1)[1].split("</table>", 1)[0]
    return [
        [unescape(cell) for cell in re.findall(r"<td>(.*?)</td>", row)]
        for row in body.split("<tr")[2:]
    ]


def test_a_mission_flights_page_says_who_flew_when(mission_review):
    page = mission_review
    info = page.read_text()
    assert "2023-11-14 22:13:20 UTC" in info  # the flight's first record
    assert "MAV_AUTOPILOT_PX4 on a MAV_TYPE_QUADROTOR, ids 1/1" in info
    assert "1.14.3 official (1a2b3c4d)" in info and "uid 0x1234" in info
    assert "the arm&#x27;s ids (recorded)</th><td>1/50" in info
    assert "[mavlink]" in info  # the configuration replayed, every key


def test_a_mission_flights_page_lists_the_messages_and_the_mission(mission_review):
    page = mission_review
    html = page.read_text()
    texts = _table(html, "messages")
    assert ["4.00", "1/1", "INFO", mission_flight.MISSION_TEXT] in texts
    arm = [t for t in texts if t[1] == "1/50 (arm)"]
    assert any(t[3] == "intercepting a level target" for t in arm), arm
    # a text longer than one STATUSTEXT arrives in chunks and is shown whole
    assert any("out of reach" in t[3] and "links reach" in t[3] for t in arm), arm
    timeline = _table(html, "mission")
    modes = [(float(t), v) for t, what, v in timeline if what == "mode"]
    assert [v for _, v in modes] == ["POSCTL (disarmed)", "TAKEOFF (armed)", "MISSION (armed)",
                                     "LAND (armed)"]  # fmt: skip
    assert [float(t) for t, _ in modes] == pytest.approx([m[0] for m in mission_flight.MODES])
    items = [v for _, what, v in timeline if what == "mission item"]
    assert items == [f"{seq} of 6" for _, seq in mission_flight.ITEMS]


def test_each_command_is_shown_with_its_own_answer(mission_review):
    page = mission_review
    rows = {(r[0], r[3]): r for r in _table(page.read_text(), "commands")}
    grab = rows[(f"{mission_flight.GRAB_S:.2f}", "MAV_CMD_DO_GRIPPER")]
    assert grab[1:3] == ["1/1", "1/50"] and grab[5] == "2"  # sent twice: one command
    assert grab[6:8] == ["ACCEPTED", "1/50"]
    release = rows[(f"{mission_flight.RELEASE_S:.2f}", "MAV_CMD_DO_GRIPPER")]
    assert release[6] == "ACCEPTED"
    mode = rows[(f"{mission_flight.SET_MODE_S:.2f}", "MAV_CMD_DO_SET_MODE")]
    assert mode[1:3] == ["255/190", "1/1"] and mode[6:9] == ["ACCEPTED", "1/1", "20 ms"]
    unanswered = rows[
        (f"{mission_flight.UNANSWERED_S:.2f}", "MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES")
    ]
    assert unanswered[6] == "no answer"


def test_the_refusals_are_the_arms_own_counts_and_the_target_distance_is_traced(
    mission_review,
):
    """The out-of-reach stream is refused update by update, and no COMMAND_ACK says so: the
    page counts what the arm counted (before: "refusals: none")."""
    page = mission_review
    summary = (page.parent / "summary.txt").read_text()
    found = re.search(r"refusals: (\d+) counted by the recorded arm", summary)
    assert found, summary
    counted = int(found[1])
    rows = list(csv.DictReader((page.parent / "arm_state.csv").open()))
    assert counted == int(rows[-1]["refusals"]) >= 20  # 2 s of a 10 Hz stream out of reach
    assert "OUT_OF_REACH" in summary
    # the magnet's distance from the tracked object, while the intercept follows it
    near = [float(r["target_distance_mm"]) for r in rows if r["target_distance_mm"]]
    radius_mm = 1000 * GRAB_CAPTURE_RADIUS_M
    assert near and min(near) < radius_mm < max(near)
    on = next(r for r in rows if r["magnet"] == "MAGNETISING")
    assert math.isfinite(float(on["target_distance_mm"]))
    # where the magnet came on, in the summary; where the arm judged it on the object, in its
    # own words on the page (the magnet stays on the target until then)
    found = re.search(r"magnet to target \(intercept\): closest \d+ mm, at each grab sent \d+ "
                      r"mm, as the magnet came on (\d+) mm", summary)  # fmt: skip
    assert found, summary
    said = re.search(r"the magnet, on, came (\d+) mm from it", page.read_text())
    assert said and int(said[1]) <= radius_mm, said
    # the tracking error is a distance (mm), not a joint's lag in degrees
    assert re.search(r"worst tracking error \(hold\): \d+\.\d mm", summary), summary


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def test_the_mission_page_draws_its_figures_in_a_browser(mission_review: Path, tmp_path: Path):
    """Headless Chromium opens the page from disk (no network): plotly draws the three
    figures, the key parts are in the DOM, and the screenshot is a picture, not a blank."""
    browser = _chromium()
    if browser is None:
        pytest.skip("no chromium (make .venv/.installed installs Debian's)")
    shot = tmp_path / "page.png"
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
                "--window-size=1400,3000",
                f"--screenshot={shot}",
                "--dump-dom",
                mission_review.as_uri(),
            ],
            capture_output=True,
            text=True,
            timeout=180,
            check=True,
        ).stdout
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    # the page's own script counts the figures plotly drew (an SVG in each)
    assert 'data-plots="3"' in dom, dom[-500:]
    for element in ("flight-info", "summary", "commands", "messages", "mission", "csv"):
        assert f'id="{element}"' in dom, element
    assert dom.count('class="main-svg"') >= 3 and "MAV_CMD_DO_GRIPPER" in dom
    import matplotlib.image

    pixels = matplotlib.image.imread(shot)
    assert pixels.shape[:2] == (3000, 1400)
    colours = {tuple(p) for p in pixels[::7, ::7, :3].reshape(-1, 3).round(2).tolist()}
    assert len(colours) > 50, len(colours)  # text, lines and the plots' colours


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
    # the log holds no arm: the messages are the replayed arm's
    texts = _table((out / "index.html").read_text(), "messages")
    assert ["replayed arm", "INFO", "board up (boot 1)"] in [t[1:] for t in texts], texts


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
