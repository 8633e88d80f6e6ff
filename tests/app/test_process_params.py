"""The real process over UDP: parameters set, refused and persisted across a restart; the list
downloaded whole beside another station's requests, through MAVProxy too, and in a full peer
table."""

import math
import re
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.tools.demo import free_udp_port, stop_process
from tests.mavlink.senders import repeated, steady_senders

COMPID = 50
MAV_PARAM_TYPE_REAL32 = 9


class Gcs:
    """A ground station on a plain UDP socket speaking the project's dialect."""

    def __init__(self, port: int, sysid: int = 255) -> None:
        self.addr = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(0.05)
        self.mav = dialect.MAVLink(None, srcSystem=sysid, srcComponent=190)
        self.mav.robust_parsing = True

    def send(self, msg: object) -> None:
        self.sock.sendto(msg.pack(self.mav), self.addr)  # type: ignore[attr-defined]

    def heartbeat(self) -> None:
        self.send(dialect.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))

    def wait_for(self, kind: str, timeout_s: float = 10.0, **match: object) -> Any:
        for msg in self.messages(timeout_s):
            if msg.get_type() == kind and all(getattr(msg, k) == v for k, v in match.items()):
                return msg
        raise AssertionError(f"no {kind} {match} within {timeout_s} s")

    def messages(self, timeout_s: float) -> Iterator[Any]:
        """What arrives within ``timeout_s``, with a heartbeat every 0.5 s."""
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
            yield from self.mav.parse_buffer(data) or []

    def param_list(self) -> None:
        self.send(dialect.MAVLink_param_request_list_message(1, COMPID))

    def param_set(self, name: str, value: float) -> None:
        self.send(
            dialect.MAVLink_param_set_message(
                1, COMPID, name.encode(), value, MAV_PARAM_TYPE_REAL32
            )
        )

    def param_read(self, name: str) -> None:
        self.send(dialect.MAVLink_param_request_read_message(1, COMPID, name.encode(), -1))


def download(gcs: Gcs, timeout_s: float = 5.0) -> tuple[set[int], int]:
    """Ask the list; the indices that came (until all ``param_count`` did) and that count."""
    gcs.param_list()
    indices: set[int] = set()
    count = -1
    for msg in gcs.messages(timeout_s):
        if msg.get_type() == "PARAM_VALUE":
            indices.add(msg.param_index)
            count = msg.param_count
            if len(indices) == count:
                break
    return indices, count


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


@contextmanager
def another_station_asking_for_the_list(port: int) -> Iterator[None]:
    """A second station (sysid 254) sends PARAM_REQUEST_LIST five times a second meanwhile."""
    other = Gcs(port, sysid=254)

    def ask() -> None:
        other.heartbeat()
        other.param_list()

    try:
        with repeated(ask, 0.2):
            yield
    finally:
        other.sock.close()


@pytest.mark.slow
def test_a_download_finishes_while_another_station_asks_for_the_list_five_times_a_second(
    process_factory,
):
    """Each requester has its own place in the list: the other's requests restart only theirs."""
    port = free_udp_port()
    process_factory(port)
    gcs = Gcs(port)
    gcs.wait_for("HEARTBEAT", type=48)
    with another_station_asking_for_the_list(port):
        for _msg in gcs.messages(1.0):  # its stream runs (the values before ours do not count)
            pass
        indices, count = download(gcs)
        assert indices == set(range(count)), f"{len(indices)} of {count}"
    for _msg in gcs.messages(1.5):  # what the two downloads still owe (a table each at most)
        pass
    assert [m for m in gcs.messages(1.0) if m.get_type() == "PARAM_VALUE"] == []  # finished


@pytest.mark.slow
def test_a_download_is_answered_whole_while_steady_senders_fill_the_peer_table(process_factory):
    """40 valid and 24 garbage senders, each from a host of its own: the downloader's address
    is kept (it is owed the list) instead of churning among the new peers."""
    port = free_udp_port()
    process_factory(port)
    gcs = Gcs(port)
    gcs.wait_for("HEARTBEAT", type=48)
    with steady_senders(port, own_hosts=True, rate_hz=20.0):  # faster than the list goes out
        time.sleep(3.0)  # silent for longer than keep_s: its place taken, then pushed out
        got = [download(gcs) for _ in range(3)]
    assert [len(indices) for indices, _count in got] == [count for _indices, count in got]


@pytest.mark.slow
def test_mavproxys_parameter_download_finishes_while_another_station_asks_for_the_list(
    process_factory, tmp_path: Path
):
    """MAVProxy's own download (``set target_component 50``): it asks the list once it hears
    us, then only for the values missing after a second without PARAM_VALUE, which never comes
    while another station's list runs; so its download has to be whole by itself."""
    mavproxy = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))
    assert mavproxy, "MAVProxy is installed by the Makefile's set-up (make test)"
    port = free_udp_port()
    process_factory(port)
    Gcs(port).wait_for("HEARTBEAT", type=48)
    out = tmp_path / "mavproxy.out"
    with another_station_asking_for_the_list(port), out.open("w") as printed:
        router = subprocess.Popen(
            [
                sys.executable, mavproxy, f"--master=udpout:127.0.0.1:{port}",
                "--daemon", "--non-interactive", "--nowait", "--default-modules=param",
                "--cmd=set target_component 50", f"--state-basedir={tmp_path}",
            ],
            stdout=printed, stderr=subprocess.STDOUT, cwd=tmp_path,
        )  # fmt: skip
        try:
            end = time.monotonic() + 15.0
            while "Received" not in out.read_text() and time.monotonic() < end:
                time.sleep(0.2)
        finally:
            stop_process(router)
    assert re.search(r"^Received (\d+) parameters$", out.read_text(), re.M), out.read_text()
