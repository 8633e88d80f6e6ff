"""``payload-ctrl check`` against the emulated board on a pty and the simulated vehicle on
loopback UDP, as real processes: healthy, and with each fault it knows."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from mcu_emulator.firmware.config import FIRMWARE_VERSION
from payload_ctrl.app.preflight import (
    BoardObservation,
    CheckVerdict,
    Finding,
    RunningController,
    exit_status,
    judge_board,
)
from payload_ctrl.app.preflight.service import (
    ArmStatusSeen,
    ServiceObservation,
    client_url,
    controller_url,
    judge_service,
)
from payload_ctrl.board.protocol import NO_SERVO_ID, WHOLE_POLL_FIRMWARE, MagnetReport, StatusBits
from payload_ctrl.board.reports import InfoReport, ServoInfo, ServoReport, StatusReport
from payload_ctrl.config import load_config
from payload_ctrl.mavlink.status import PayloadStatusFlags
from payload_ctrl.tools.demo import free_udp_port, started

PY = sys.executable
HEALTHY_BOARD = {
    "boot_count": 3,
    "magnet_record": "OFF",
    "magnet_changing": False,
    "magnet": "OFF",
    "servo_ticks": [512, 819, 205],
}


@contextlib.contextmanager
def bench(
    folder: Path, board_flags: tuple[str, ...] = (), vehicle_flags: tuple[str, ...] = ()
) -> Iterator[tuple[str, str]]:
    """An emulated board (healthy flash: magnet OFF) and a simulated vehicle; yields the board's
    pty and the MAVLink URL to listen on."""
    state = folder / "board-state.json"
    state.write_text(json.dumps(HEALTHY_BOARD))
    port = free_udp_port()
    board_args = [PY, "-m", "mcu_emulator", "--state", str(state), *board_flags]
    vehicle_args = [PY, "-m", "sitl_scripts.vehicle", "--link", f"udpout:127.0.0.1:{port}"]
    with (
        started(board_args, folder / "emulator.log") as board,
        started([*vehicle_args, *vehicle_flags], folder / "vehicle.log"),
    ):
        assert board.stdout is not None
        yield board.stdout.readline().strip(), f"udpin:127.0.0.1:{port}"


def check(*args: str, listen_s: float = 1.5) -> tuple[int, dict[str, Any]]:
    """``payload-ctrl check --json`` with ``args``: its exit code and its report."""
    out = subprocess.run(
        [PY, "-m", "payload_ctrl.cli", "check", "--json", "--listen-s", str(listen_s), *args],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert out.stderr == "", out.stderr
    return out.returncode, json.loads(out.stdout)


def verdicts(doc: dict[str, Any]) -> dict[str, str]:
    """check -> the worst verdict of its rows."""
    order = ["skip", "pass", "warn", "fail"]
    worst: dict[str, str] = {}
    for f in doc["findings"]:
        old = worst.get(f["check"], "skip")
        worst[f["check"]] = max(old, f["verdict"], key=order.index)
    return worst


def finding(doc: dict[str, Any], check: str, verdict: str = "") -> dict[str, str]:
    """The first row of ``check`` that did not pass (or, with ``verdict``, of that verdict)."""
    found: dict[str, str] = next(
        f
        for f in doc["findings"]
        if f["check"] == check and (f["verdict"] == verdict if verdict else f["verdict"] != "pass")
    )
    return found


@pytest.fixture(scope="module")
def healthy(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, str, Path]]:
    """One healthy bench for the tests that need no fault in the board or the vehicle: the
    board's pty, the MAVLink URL and the emulator's state file."""
    folder = tmp_path_factory.mktemp("bench")
    with bench(folder) as (pty, url):
        yield pty, url, folder / "board-state.json"


@pytest.fixture
def config(tmp_path: Path) -> Path:
    path = tmp_path / "payload-ctrl.toml"
    path.write_text(f'[log]\ntlog_path = "{tmp_path / "rec" / "flight.tlog"}"\n')
    (tmp_path / "rec").mkdir()
    return path


def test_healthy_bench_passes(healthy: tuple[str, str, Path], config: Path) -> None:
    pty, url, state = healthy
    time.sleep(0.3)  # the emulator saves its state every 50 ms
    before = json.loads(state.read_text())  # the horns as they settled under the arm's weight
    status, doc = check("--config", str(config), "--board", pty, "--mavlink", url)
    time.sleep(0.3)
    after = json.loads(state.read_text())
    # read-only: nothing moved, the magnet is as it was
    assert after["servo_ticks"] == before["servo_ticks"]
    park = HEALTHY_BOARD["servo_ticks"]
    assert isinstance(park, list)
    assert all(abs(a - b) <= 8 for a, b in zip(after["servo_ticks"], park, strict=True))
    assert after["magnet"] == after["magnet_record"] == "OFF"
    v = verdicts(doc)
    assert status == 0, doc
    assert doc["status"] == 0
    for name in ("configuration", "board link", "servo 1 (id 1)", "servo 2 (id 2)"):
        assert v[name] == "pass", name
    assert v["servo 3 (id 3)"] == v["servo supply"] == v["magnet"] == "pass"
    assert v["autopilot"] == v["attitude"] == v["recording"] == "pass"
    assert v["board firmware"] == "pass"
    firmware = finding(doc, "board firmware", "pass")
    version = ".".join(map(str, FIRMWARE_VERSION))  # the emulated board's
    assert firmware["detail"] == f"firmware {version} (build id unknown); drives servo ids 1, 2, 3"
    servo = finding(doc, "servo 2 (id 2)", "pass")
    assert servo["detail"].endswith("; AX-12A (model 12, firmware 24)")
    assert finding(doc, "magnet", "pass")["detail"] == "OFF (as the board last drove it)"
    autopilot = next(f for f in doc["findings"] if f["check"] == "autopilot")
    assert autopilot["detail"] == "sysid 1, ArduPilot, quadrotor, disarmed"


def test_no_board_fails_with_what_to_try(
    healthy: tuple[str, str, Path], tmp_path: Path, config: Path
) -> None:
    url = healthy[1]
    status, doc = check(
        "--config", str(config), "--board", str(tmp_path / "ttyNOPE"), "--mavlink", url
    )
    assert status == 2
    f = finding(doc, "board link")
    assert f["verdict"] == "fail" and "cannot open" in f["detail"]
    assert "/dev/serial/by-id/" in f["todo"]
    assert verdicts(doc)["attitude"] == "pass"  # the other checks still ran


def test_a_servo_with_the_wrong_id_fails_naming_it(tmp_path: Path, config: Path) -> None:
    with bench(tmp_path, board_flags=("--servo-id", "2=4")) as (pty, url):
        status, doc = check("--config", str(config), "--board", pty, "--mavlink", url)
    assert status == 2
    v = verdicts(doc)
    assert v["servo 2 (id 2)"] == "fail" and v["servo 1 (id 1)"] == v["servo 3 (id 3)"] == "pass"
    f = finding(doc, "servo 2 (id 2)")
    assert f["detail"] == (
        "wrong servo id: no servo answers id 2, one answers id 4 (the board's bus scan)"
    )
    assert f["todo"].startswith("set that servo's id to 2 (control table ID, address 3)")


def test_a_servo_of_another_model_fails_naming_the_model(tmp_path: Path, config: Path) -> None:
    with bench(tmp_path, board_flags=("--servo-model", "3=18")) as (pty, _url):
        status, doc = check("--config", str(config), "--board", pty, "--no-mavlink")
    assert status == 2
    f = finding(doc, "servo 3 (id 3)")
    assert f["detail"].startswith("model 18, not an AX-12A (12); tick ")
    assert "fit an AX-12A" in f["todo"]


def test_no_attitude_fails_with_the_stream_settings(tmp_path: Path, config: Path) -> None:
    with bench(tmp_path, vehicle_flags=("--attitude-hz", "0")) as (pty, url):
        status, doc = check("--config", str(config), "--board", pty, "--mavlink", url)
    assert status == 2
    assert verdicts(doc)["autopilot"] == "pass"
    f = finding(doc, "attitude")
    assert f["verdict"] == "fail" and "SRn_EXTRA1" in f["todo"] and "MAV_n_RATE" in f["todo"]


def test_an_unwritable_log_directory_fails(healthy: tuple[str, str, Path], tmp_path: Path) -> None:
    pty, url, _ = healthy
    config = tmp_path / "payload-ctrl.toml"
    config.write_text('[log]\ntlog_path = "/proc/payload-ctrl/flight.tlog"\n')
    status, doc = check("--config", str(config), "--board", pty, "--mavlink", url)
    assert status == 2
    f = finding(doc, "recording")
    assert f["verdict"] == "fail" and "/proc/payload-ctrl" in f["detail"]


def test_an_armed_vehicle_is_a_warning_and_the_table_says_what_to_do(
    tmp_path: Path, config: Path
) -> None:
    with bench(tmp_path, vehicle_flags=("--armed",)) as (pty, url):
        argv = ["check", "--config", str(config), "--board", pty, "--mavlink", url]
        out = subprocess.run(
            [PY, "-m", "payload_ctrl.cli", *argv, "--listen-s", "1.5"],
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )
    assert out.returncode == 1, out.stdout
    assert "WARN  autopilot" in out.stdout and "ARMED" in out.stdout
    assert "-> disarm for bench work" in out.stdout
    assert out.stdout.rstrip().endswith("10 passed, 1 warnings, 0 failed, 2 skipped")


def test_a_refused_configuration_is_a_failed_check(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[control]\ntilt_limit_deg = 95.0\n")
    status, doc = check("--config", str(bad), "--no-mavlink")
    assert status == 2
    assert doc["findings"][0]["check"] == "configuration"
    assert "control.tilt_limit_deg" in doc["findings"][0]["detail"]


def test_beside_a_running_controller_check_reads_its_state_and_passes(
    healthy: tuple[str, str, Path], tmp_path: Path, config: Path
) -> None:
    """The service holds the board's port and the MAVLink port the vehicle sends to: check asks
    the controller over MAVLink (before: FAIL, exit 2, every servo line skipped)."""
    pty, url, _ = healthy
    controller = [PY, "-m", "payload_ctrl.cli", "run", "--board", pty, "--log", ""]
    log = tmp_path / "controller.log"
    with started([*controller, "--mavlink", url], log):
        deadline = time.monotonic() + 30
        while "arm PARKED" not in log.read_text():
            assert time.monotonic() < deadline, "the controller did not start"
            time.sleep(0.1)
        status, doc = check("--config", str(config), "--board", pty)
        calibrate = ["calibrate", "--config", str(config), "--board", pty, "--no-autopilot"]
        cal = subprocess.run(
            [PY, "-m", "payload_ctrl.cli", *calibrate],
            capture_output=True,
            text=True,
            timeout=30,
            check=False,
        )
        after = log.read_text()
    assert status == 0, doc
    seen = verdicts(doc)
    assert {k: seen[k] for k in ("controller", "board link", "servos", "arm", "magnet")} == {
        "controller": "pass",
        "board link": "pass",
        "servos": "pass",
        "arm": "pass",
        "magnet": "pass",
    }
    assert seen["attitude"] == "pass"  # the vehicle's attitude reaches the controller
    assert "as the running controller reads it" in finding(doc, "board link", "pass")["detail"]
    assert "not on MAVLink" in finding(doc, "servo detail")["detail"]
    assert "is the running controller's port" in finding(doc, "autopilot")["detail"]
    assert "board lost" not in after and "reconnect" not in after, after  # its port left alone
    assert cal.returncode == 2 and "open in a running controller" in cal.stderr


def _service(flags: int, board_age_ms: int = 20, state: int = 1) -> ServiceObservation:
    seen = ServiceObservation("udpout:127.0.0.1:14560", heartbeat=(1, 50, 3), listened_s=1.5)
    seen.status = ArmStatusSeen(state, 0, PayloadStatusFlags(flags), board_age_ms, 18, 0, 0)
    return seen


RUNNING = RunningController(4242, ("payload-ctrl", "run", "--config", "/var/lib/x.toml"))


def test_what_the_running_controller_reports_is_judged_as_it_is() -> None:
    ok = PayloadStatusFlags.BOARD_LINK_OK | PayloadStatusFlags.ATTITUDE_OK
    rows = {f.check: f.verdict for f in judge_service(_service(ok), RUNNING)}
    assert exit_status(judge_service(_service(ok), RUNNING)) == 0, rows
    faulty = judge_service(_service(ok | PayloadStatusFlags.SERVO_ERROR), RUNNING)
    assert {f.check: f.verdict for f in faulty}["servos"] is CheckVerdict.FAIL
    lost = {
        f.check: f for f in judge_service(_service(PayloadStatusFlags.ATTITUDE_OK, 65535), RUNNING)
    }
    assert lost["board link"].verdict is CheckVerdict.FAIL
    assert "latest: none" in lost["board link"].detail
    no_attitude = judge_service(_service(PayloadStatusFlags.BOARD_LINK_OK), RUNNING)
    assert {f.check: f.verdict for f in no_attitude}["attitude"] is CheckVerdict.FAIL
    fault = judge_service(_service(ok, state=5), RUNNING)
    assert {f.check: f.verdict for f in fault}["arm"] is CheckVerdict.FAIL
    silent = ServiceObservation("udpout:127.0.0.1:14560", listened_s=1.5)
    assert [f.verdict for f in judge_service(silent, RUNNING)] == [CheckVerdict.FAIL]


def test_the_controller_is_asked_at_the_port_it_listens_on() -> None:
    assert client_url("udpin:0.0.0.0:14560") == "udpout:127.0.0.1:14560"
    assert client_url("udpin:127.0.0.1:14561") == "udpout:127.0.0.1:14561"
    assert client_url("tcpin:0.0.0.0:5760") == "tcp:127.0.0.1:5760"
    assert client_url("udpout:127.0.0.1:14550") is None  # it connects out
    assert client_url("/dev/ttyAMA0,921600") is None
    given = RunningController(7, ("payload-ctrl", "run", "--mavlink", "udpin:0.0.0.0:14999"))
    assert controller_url(given, load_config(None)) == "udpin:0.0.0.0:14999"
    assert controller_url(RUNNING, load_config(None)) == load_config(None).mavlink.url


# ---------------------------------------------------------------- the board's identity, judged


def _observed(info: InfoReport | None = None, refused: bool = False) -> BoardObservation:
    servos = (ServoReport(512, 0, 0, 32), ServoReport(819, 0, 0, 32), ServoReport(205, 0, 0, 32))
    status = StatusReport(
        5, 3, StatusBits.NONE, MagnetReport.OFF, (False, False, False), 120, 0, servos
    )
    return BoardObservation("/dev/payload-board", None, status, 0.02, info, refused)


def _info(ids: tuple[int, int, int]) -> InfoReport:
    servos = tuple(ServoInfo(i, 12, 24, 1023, 90) for i in ids)
    return InfoReport((1, 1, 0), 0x8A4210E0, NO_SERVO_ID, (servos[0], servos[1], servos[2]))


def _rows(observation: BoardObservation) -> dict[str, Finding]:
    return {f.check: f for f in judge_board(observation, load_config(None))}


def test_an_older_firmware_without_info_is_not_reported_and_nothing_fails() -> None:
    rows = _rows(_observed(refused=True))
    assert rows["board firmware"].verdict is CheckVerdict.SKIP
    assert (
        rows["board firmware"].detail
        == "not reported (the firmware refused INFO: older than 1.1.0)"
    )
    assert rows["servo 1 (id 1)"].verdict is CheckVerdict.PASS
    assert rows["servo 1 (id 1)"].detail.endswith("; model not reported")
    assert exit_status(list(rows.values())) == 0


def test_a_board_built_for_other_ids_than_the_configuration_fails() -> None:
    rows = _rows(_observed(_info((1, 2, 4))))
    f = rows["board firmware"]
    assert f.verdict is CheckVerdict.FAIL
    assert f.detail == (
        "firmware 1.1.0 (build 8a4210e0); the board drives servo ids [1, 2, 4], the"
        " configuration has [1, 2, 3]"
    )
    assert "fix arm.jN.servo_id" in f.todo


def test_a_firmware_whose_status_may_mix_polls_is_warned_of() -> None:
    f = _rows(_observed(_info((1, 2, 3))))["board firmware"]  # 1.1.0
    assert f.verdict is CheckVerdict.WARN
    assert "before 1.3.0 a STATUS may show a poll not read whole" in f.detail
    assert f.todo == "flash firmware 1.3.0 or later (make firmware)"
    assert FIRMWARE_VERSION >= WHOLE_POLL_FIRMWARE  # the firmware built here is not warned of


def test_a_board_that_sends_no_info_is_said_to_have_been_listened_to_for_the_whole_wait():
    from payload_ctrl.app.preflight.board import BoardObservation, _judge_firmware
    from payload_ctrl.config import default_config

    seen = BoardObservation("/dev/ttyX", None, None, 0.02, listened_s=1.0)
    finding = _judge_firmware(seen, default_config())
    assert "no INFO within 1.0 s" in str(finding)


def key_config(folder: Path, key: Path) -> Path:
    path = folder / "payload-ctrl.toml"
    path.write_text(f'[mavlink]\nsigning_key_file = "{key}"\n[log]\ntlog_path = ""\n')
    return path


def signing_finding(config: Path) -> dict[str, str]:
    _, doc = check("--config", str(config), "--board", "loop://", "--no-mavlink",
                   "--board-timeout-s", "0.1")  # fmt: skip
    found: dict[str, str] = next(f for f in doc["findings"] if f["check"] == "signing key")
    return found


@pytest.mark.parametrize(
    ("key_mode", "timestamp_mode", "verdict", "detail", "todo"),
    [
        (0o600, None, "pass", "{key} is a valid key, mode and owner safe", ""),
        (0o640, None, "warn", "{key} has mode 0640 (group-readable): others can read it",
         "chmod 600 {key}"),
        (0o666, None, "fail", "{key} has mode 0666 (group- and world-writable): others can"
         " change it", "chmod 600 {key}"),
        (0o600, 0o666, "fail", "{key}.timestamp has mode 0666 (group- and world-writable): others"
         " can change it", "chmod 600 {key}.timestamp"),
    ],
    ids=["safe", "readable", "writable", "writable timestamp"],
)  # fmt: skip
def test_the_signing_key_is_judged_as_run_judges_it(
    tmp_path: Path,
    key_mode: int,
    timestamp_mode: int | None,
    verdict: str,
    detail: str,
    todo: str,
) -> None:
    """Before: any key file that read passed, whoever could write it or the files beside it."""
    key = tmp_path / "mavlink.key"
    key.write_text("ab" * 32 + "\n")
    key.chmod(key_mode)
    if timestamp_mode is not None:
        timestamp = tmp_path / "mavlink.key.timestamp"
        timestamp.write_text("5\n")
        timestamp.chmod(timestamp_mode)
    found = signing_finding(key_config(tmp_path, key))
    assert found["verdict"] == verdict
    assert found["detail"].endswith(detail.format(key=key))
    assert found["todo"] == todo.format(key=key)


def test_a_missing_key_says_so_and_what_to_do_not_the_usb_cable(tmp_path: Path) -> None:
    key = tmp_path / "absent.key"
    found = signing_finding(key_config(tmp_path, key))
    assert found["verdict"] == "fail"
    assert found["detail"] == f"signing key file {key}: No such file or directory"
    assert found["todo"].startswith("create it (64 hex characters or 32 bytes, mode 600")
    assert "USB" not in found["todo"]
