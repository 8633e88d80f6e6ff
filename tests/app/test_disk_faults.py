"""A disk that turns read-only or fills up: the running controller says what it could not save
and keeps flying; at start, a directory it cannot write is one clear line and exit 2.

The faults are real (tests/app/mounts.py): a tmpfs remounted read-only gives EROFS, a tiny tmpfs
filled to the last block gives ENOSPC.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app import process as process_module
from payload_ctrl.app import upkeep as upkeep_module
from payload_ctrl.app.ports import Endpoints
from payload_ctrl.config import load_config
from payload_ctrl.mavlink.signing import timestamp_path
from payload_ctrl.tools.demo import free_udp_port
from tests.app.mounts import fill, remount_read_only, tmpfs
from tests.app.parked import Parked, park_status, parked_process

KEY = "ab" * 32


def texts(parked: Parked) -> list[str]:
    return [m.text for m in parked.received() if m.get_type() == "STATUSTEXT"]


def pump_until(parked: Parked, done: Callable[[], bool], timeout_s: float = 3.0) -> bool:
    """Step the process, the board reporting the park pose, until ``done()``."""

    def board_alive_and_done() -> bool:
        os.write(parked.master, park_status())
        return done()

    return parked.step_until(board_alive_and_done, timeout_s)


def until_text(parked: Parked, wanted: str, seen: list[str], timeout_s: float = 3.0) -> bool:
    """Step until a STATUSTEXT holding ``wanted`` came; every text so far into ``seen``."""
    parked.heartbeat()

    def done() -> bool:
        seen.extend(texts(parked))
        return any(wanted in t for t in seen)

    return pump_until(parked, done, timeout_s)


def moves_still_work(parked: Parked) -> None:
    parked.send_move(0.10, 0.0, 0.23)
    assert pump_until(parked, lambda: bool(parked.arm_commands()))


def test_a_key_directory_turned_read_only_is_said_and_the_controller_flies_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
):
    monkeypatch.setattr(upkeep_module, "SIGNING_PERSIST_PERIOD_S", 0.2)
    with tmpfs(tmp_path / "keys") as keys:
        (keys / "signing.key").write_text(KEY)
        config = tmp_path / "payload-ctrl.toml"
        config.write_text(f'[mavlink]\nsigning_key_file = "{keys / "signing.key"}"\n')
        with parked_process(tmp_path, config) as parked:
            process = parked.process
            assert timestamp_path(keys / "signing.key").exists()  # saved while writable
            remount_read_only(keys)
            seen: list[str] = []
            with caplog.at_level(logging.ERROR, logger="payload_ctrl"):
                assert until_text(parked, "signing timestamp not saved", seen)
            assert "signing timestamp not saved: Read-only file system" in seen
            assert any("signing timestamp not saved" in r.getMessage() for r in caplog.records)
            assert process.internal_errors == 0
            moves_still_work(parked)
        # close() tried once more, and said nothing more than a count: no exception
        assert process.upkeep.save_failures >= 2
        # a restart on the read-only directory starts and runs
        again = process_module.PayloadProcess(
            load_config(config),
            config,
            Endpoints(f"udpin:127.0.0.1:{free_udp_port()}", "loop://"),
        )
        for _ in range(3):
            again.step(time.monotonic())
        assert again.upkeep.save_failures == 1 and again.internal_errors == 0
        again.close()


def test_a_full_recording_disk_is_said_counted_and_the_controller_flies_on(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
):
    with tmpfs(tmp_path / "logs", size_kb=64) as logs, parked_process(logs) as parked:
        process = parked.process
        recorder = process.recorder
        assert recorder is not None
        fill(logs)
        seen: list[str] = []
        with caplog.at_level(logging.ERROR, logger="payload_ctrl"):
            assert until_text(parked, "recording not saved", seen)
        until_text(parked, "(a second more)", seen, timeout_s=1.0)  # times out: all else that came
        assert "recording not saved: No space left on device" in seen
        assert recorder.lost_writes >= 1 and recorder.error == "No space left on device"
        assert process.internal_errors == 0
        moves_still_work(parked)
        assert sum("recording not saved" in t for t in seen) == 1  # said once, not per packet


def test_a_parameter_that_cannot_be_saved_is_refused_and_the_value_kept(tmp_path: Path):
    with tmpfs(tmp_path / "etc") as etc:
        config = etc / "payload-ctrl.toml"
        config.write_text("# mine\n[control]\ntilt_limit_deg = 25.0\n")
        remount_read_only(etc)
        with parked_process(tmp_path, config) as parked:
            parked.param_set("TILT_MAX_DEG", 20.0)
            got: list[Any] = []

            def answered() -> bool:
                got.extend(parked.received())
                return any(m.get_type() == "PARAM_VALUE" for m in got)

            assert parked.step_until(answered)
            (value,) = [m.param_value for m in got if m.get_type() == "PARAM_VALUE"]
            assert value == 25.0
            assert "TILT_MAX_DEG: not saved: Read-only file system" in [
                m.text for m in got if m.get_type() == "STATUSTEXT"
            ]
            assert parked.process.config.control.tilt_limit_deg == 25.0
            moves_still_work(parked)


def run_cli(*args: str, timeout_s: float = 30.0) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "payload_ctrl.cli", "run", *args]
    return subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=timeout_s)


@pytest.mark.parametrize("given_by", ["--log", "log.tlog_path"])
def test_a_read_only_log_directory_at_start_is_one_clear_line_and_exit_2(
    tmp_path: Path, given_by: str
):
    with tmpfs(tmp_path / "logs") as logs:
        remount_read_only(logs)
        config = tmp_path / "payload-ctrl.toml"
        config.write_text(f'[log]\ntlog_path = "{logs / "flight.tlog"}"\n')
        where = ("--log", str(logs / "flight")) if given_by == "--log" else ()
        done = run_cli("--config", str(config), "--mavlink", "udpin:127.0.0.1:0",
                       "--board", "loop://", *where)  # fmt: skip
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.splitlines()
    assert line.startswith("payload-ctrl run: error: ")
    assert str(logs) in line and "cannot write" in line and "(Read-only file system)" in line


def test_the_real_process_starts_and_heartbeats_with_a_read_only_key_directory(tmp_path: Path):
    with tmpfs(tmp_path / "keys") as keys:
        (keys / "signing.key").write_text(KEY)
        remount_read_only(keys)
        config = tmp_path / "payload-ctrl.toml"
        config.write_text(f'[mavlink]\nsigning_key_file = "{keys / "signing.key"}"\n')
        port = free_udp_port()
        cmd = [sys.executable, "-m", "payload_ctrl.cli", "run", "--config", str(config),
               "--mavlink", f"udpin:127.0.0.1:{port}", "--board", "loop://",
               "--log", ""]  # fmt: skip
        proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.settimeout(0.2)
        mav = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
        mav.robust_parsing = True
        heartbeats = 0
        try:
            end = time.monotonic() + 15.0
            while heartbeats < 2 and time.monotonic() < end:
                sock.sendto(mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav), ("127.0.0.1", port))
                try:
                    data = sock.recv(65536)
                except TimeoutError:
                    continue
                msgs = mav.parse_buffer(data) or []
                heartbeats += sum(m.get_type() == "HEARTBEAT" for m in msgs)
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            assert heartbeats >= 2
        finally:
            proc.send_signal(signal.SIGTERM)
            _, err = proc.communicate(timeout=10)
            sock.close()
    assert proc.returncode == 0, err
    assert "signing timestamp not saved: Read-only file system" in err
