"""The real process over UDP: parameters listed, set, refused, and persisted across a restart."""

import math
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.tools.demo import free_udp_port, stop_process

COMPID = 50
MAV_PARAM_TYPE_REAL32 = 9


class Gcs:
    """A ground station on a plain UDP socket speaking the project's dialect."""

    def __init__(self, port: int) -> None:
        self.addr = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(0.05)
        self.mav = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True

    def send(self, msg: object) -> None:
        self.sock.sendto(msg.pack(self.mav), self.addr)  # type: ignore[attr-defined]

    def heartbeat(self) -> None:
        self.send(dialect.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))

    def wait_for(self, kind: str, timeout_s: float = 10.0, **match: object) -> Any:
        end = time.monotonic() + timeout_s
        next_heartbeat = 0.0
        while time.monotonic() < end:
            if time.monotonic() >= next_heartbeat:
                next_heartbeat = time.monotonic() + 0.5
                self.heartbeat()
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            for msg in self.mav.parse_buffer(data) or []:
                if msg.get_type() == kind and all(getattr(msg, k) == v for k, v in match.items()):
                    return msg
        raise AssertionError(f"no {kind} {match} within {timeout_s} s")

    def param_set(self, name: str, value: float) -> None:
        self.send(
            dialect.MAVLink_param_set_message(
                1, COMPID, name.encode(), value, MAV_PARAM_TYPE_REAL32
            )
        )

    def param_read(self, name: str) -> None:
        self.send(dialect.MAVLink_param_request_read_message(1, COMPID, name.encode(), -1))


@pytest.fixture
def process_factory(tmp_path: Path) -> Iterator[object]:
    procs: list[subprocess.Popen[bytes]] = []
    config = tmp_path / "payload-ctrl.toml"
    config.write_text("[mavlink]\nsysid = 1\n[log]\ntlog_path = ''\n")

    def start(port: int) -> subprocess.Popen[bytes]:
        args = [
            sys.executable, "-m", "payload_ctrl.cli", "run", "--config", str(config),
            "--mavlink", f"udpin:127.0.0.1:{port}", "--board", "loop://",
        ]  # fmt: skip
        proc = subprocess.Popen(args, stderr=subprocess.PIPE)
        procs.append(proc)
        return proc

    start.config = config  # type: ignore[attr-defined]
    yield start
    for proc in procs:
        stop_process(proc)


@pytest.mark.slow
def test_a_parameter_set_survives_a_restart_and_a_refused_one_keeps_its_value(process_factory):
    port = free_udp_port()
    proc = process_factory(port)
    gcs = Gcs(port)
    gcs.wait_for("HEARTBEAT", type=48)
    gcs.param_set("TILT_MAX_DEG", 22.5)
    answer = gcs.wait_for("PARAM_VALUE", param_id="TILT_MAX_DEG")
    assert answer.param_value == pytest.approx(22.5)
    gcs.param_set("TILT_MAX_DEG", float("nan"))
    kept = gcs.wait_for("PARAM_VALUE", param_id="TILT_MAX_DEG")
    assert kept.param_value == pytest.approx(22.5)
    gcs.param_set("TILT_MAX_DEG", 120.0)
    kept = gcs.wait_for("PARAM_VALUE", param_id="TILT_MAX_DEG")
    assert kept.param_value == pytest.approx(22.5)
    assert stop_process(proc, timeout_s=10.0) == 0  # a clean stop, the set saved
    assert "tilt_limit_deg = 22.5" in process_factory.config.read_text()

    port = free_udp_port()
    process_factory(port)
    gcs = Gcs(port)
    gcs.wait_for("HEARTBEAT", type=48)
    gcs.param_read("TILT_MAX_DEG")
    again = gcs.wait_for("PARAM_VALUE", param_id="TILT_MAX_DEG")
    assert again.param_value == pytest.approx(22.5)
    assert not math.isnan(again.param_value)
