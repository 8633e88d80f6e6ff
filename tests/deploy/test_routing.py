"""The routing recipes of docs/deploy/ as written.

``mavproxy.sh``: a real MAVProxy 1.8.75 with the script's own options (only the devices, ports
and directory put where this machine has them: the flight controller's UART is the simulated
vehicle's UDP link) shares the autopilot between the controller and a ground station, and the
ground station reaches the arm the way the script says, carrying a whole capture
(docs/operations.md step 13). ``mavlink-router.conf``: the program cannot be installed here (no
package in the registries), so its file is checked against the syntax mavlink-router documents
(examples/config.sample in its repository)."""

from __future__ import annotations

import ipaddress
import re
import shlex
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink import mavutil

from payload_ctrl.tools.demo import free_udp_port
from tests.system.conftest import start_ready
from tests.system.harness import Child, RunningSystem

KIT = Path(__file__).resolve().parents[2] / "docs" / "deploy"
UART = "/dev/ttyAMA0,921600"
MAV_AUTOPILOT_INVALID = 8


def recipe() -> tuple[list[str], str]:
    """mavproxy.sh's MAVProxy options, and the ``mavlink.url`` it tells payload-ctrl to use."""
    text = (KIT / "mavproxy.sh").read_text(encoding="utf-8")
    command = text.split("exec mavproxy.py", 1)[1].replace("\\\n", " ")
    url = re.search(r'mavlink\.url = "([^"]+)"', text)
    assert url, "mavproxy.sh says which mavlink.url payload-ctrl listens on"
    return shlex.split(command), url.group(1)


class ThroughMavproxy(RunningSystem):
    """The system with MAVProxy between the vehicle and the controller, as mavproxy.sh runs it;
    ``gcs_router_port`` is the ground station's port MAVProxy sends the autopilot to."""

    def start(self) -> RunningSystem:
        options, url = recipe()
        mavproxy = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))
        assert mavproxy, "MAVProxy is installed by the Makefile's set-up (make test)"
        uart = free_udp_port()
        self.gcs_router_port = free_udp_port()
        put = {
            UART: f"udpout:127.0.0.1:{uart}",
            "127.0.0.1:14560": f"127.0.0.1:{self.companion_port}",
            "$GCS_IP:14550": f"127.0.0.1:{self.gcs_router_port}",
            "/var/lib/mavproxy": str(self.folder / "mavproxy-state"),
        }
        for was, now in put.items():
            assert any(was in o for o in options), f"mavproxy.sh has no {was}"
            options = [o.replace(was, now) for o in options]
        (self.folder / "mavproxy-state").mkdir()
        self.mavproxy = Child("mavproxy", [sys.executable, mavproxy, *options], self.folder / "mp")
        listen = url.replace("14560", str(self.companion_port))
        at = self.controller.args.index(f"udpin:127.0.0.1:{self.companion_port}")
        self.controller.args[at] = listen
        at = self.vehicle.args.index(f"udpout:127.0.0.1:{self.companion_port}")
        self.vehicle.args[at] = f"udpin:127.0.0.1:{uart}"  # the UART: MAVProxy's master
        self.children.append(self.mavproxy)
        super().start()
        self.mavproxy.start()
        return self


@pytest.fixture
def through_mavproxy(tmp_path: Path) -> Iterator[ThroughMavproxy]:
    system = start_ready(tmp_path, kind=ThroughMavproxy)
    assert isinstance(system, ThroughMavproxy)
    yield system
    print(system.diagnostics())
    system.close()


@pytest.mark.slow
def test_the_mavproxy_recipe_carries_a_capture_from_a_ground_station(
    through_mavproxy: ThroughMavproxy, tmp_path: Path
):
    """The ground station hears the autopilot on the port MAVProxy sends to (14550) and drives
    the whole capture of step 13 on the arm's own port (14560), as the script says: MAVProxy
    forwards an --out link's packets to its master only, so the arm on one --out and the ground
    station on another never hear each other through it (there the arm is not heard at all)."""
    system = through_mavproxy
    router = mavutil.mavlink_connection(f"udpin:127.0.0.1:{system.gcs_router_port}")
    try:
        seen: set[tuple[int, int]] = set()
        autopilot = None
        for _ in range(400):
            msg = router.recv_match(type="HEARTBEAT", blocking=True, timeout=0.05)
            if msg is not None:
                seen.add((msg.get_srcSystem(), msg.get_srcComponent()))
                if msg.autopilot != MAV_AUTOPILOT_INVALID:
                    autopilot = msg
            if autopilot is not None and len(seen) > 1:
                break
        assert autopilot is not None, f"no autopilot heartbeat through MAVProxy; saw {seen}"
        assert (1, 50) not in seen, "the arm is not forwarded from one --out to another"
    finally:
        router.close()
    done = subprocess.run(
        [
            sys.executable, "-m", "sitl_scripts.ground_station", "--link",
            f"udpout:127.0.0.1:{system.companion_port}", "--target", "0.10,0.0,0.28",
        ],
        capture_output=True, text=True, timeout=90, check=False,
    )  # fmt: skip
    assert done.returncode == 0, f"{done.stdout}\n{done.stderr}\n{system.diagnostics()}"
    assert '"release", "result": "ACCEPTED"' in done.stdout
    system.check_alive()


# ------------------------------------------------------------------ mavlink-router.conf

ROUTER_KEYS = {
    "general": {
        "reportstats", "debugloglevel", "deduplicationperiod", "tcpserverport",
        "mavlinkdialect", "log", "logmode", "logsystemid", "minfreespace", "maxlogfiles",
        "sniffersysid", "logtelemetry",
    },
    "uartendpoint": {"device", "baud", "flowcontrol", "group"},
    "udpendpoint": {"mode", "address", "port", "group"},
    "tcpendpoint": {"address", "port", "retrytimeout", "group"},
}  # fmt: skip
"""The keys examples/config.sample documents for each section type (and every endpoint's
message and source filters, below)."""
FILTERS = {
    f"{what}{way}"
    for what in ("allowmsgid", "blockmsgid", "allowsrccomp", "blocksrccomp", "allowsrcsys",
                 "blocksrcsys")
    for way in ("out", "in")
}  # fmt: skip


def router_sections() -> list[tuple[str, str, dict[str, str]]]:
    """(section type, name, keys) in file order, read as mavlink-router reads it: case
    insensitive, ``#`` comments only on lines of their own."""
    sections: list[tuple[str, str, dict[str, str]]] = []
    for n, raw in enumerate((KIT / "mavlink-router.conf").read_text().splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        head = re.fullmatch(r"\[(\w+)(?: (\S+))?\]", line)
        if head:
            sections.append((head.group(1).lower(), head.group(2) or "", {}))
            continue
        key, eq, value = line.partition("=")
        assert eq and sections, f"line {n}: neither a section nor key = value: {raw!r}"
        assert "#" not in value, f"line {n}: a comment at the end of a line is not allowed"
        sections[-1][2][key.strip().lower()] = value.strip()
    return sections


def test_the_mavlink_router_conf_keeps_the_documented_syntax():
    sections = router_sections()
    kinds = [kind for kind, _, _ in sections]
    assert kinds.count("general") == 1
    names = [name for kind, name, _ in sections if kind != "general"]
    assert all(names) and len(set(names)) == len(names), "endpoints are named, once each"
    for kind, name, keys in sections:
        assert kind in ROUTER_KEYS, f"no section type {kind}"
        allowed = ROUTER_KEYS[kind] | (FILTERS if kind != "general" else set())
        assert set(keys) <= allowed, (name, set(keys) - allowed)
        if kind == "udpendpoint":
            assert keys["mode"].lower() in ("normal", "server")
            ipaddress.ip_address(keys["address"])
            assert 0 < int(keys["port"]) < 65536
        if kind == "uartendpoint":
            assert keys["device"].startswith("/dev/")
            assert all(b.strip().isdigit() for b in keys["baud"].split(","))
        if kind == "general":
            assert keys.get("mavlinkdialect", "auto").lower() in ("auto", "common", "ardupilotmega")
            assert keys.get("reportstats", "false").lower() in ("true", "false", "0", "1")
            assert keys.get("tcpserverport", "0").isdigit()
    # the ground station's endpoint serves whoever connects: step 13's udpout:<pi>:14550
    gcs = next(keys for kind, name, keys in sections if name == "gcs")
    assert (gcs["mode"].lower(), gcs["port"]) == ("server", "14550")
