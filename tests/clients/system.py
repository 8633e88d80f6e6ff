"""The real process with the emulated board, as real clients meet it (tests only).

``arm_system(tmp, vehicle=..., loss=...)`` starts ``payload-ctrl run`` on a pty board and, in
front of it, optionally the simulated vehicle (an ArduPilot stand-in that routes and drops the
dialect's messages) and a lossy relay; it yields where a client connects (a UDP port on
127.0.0.1) and, at the end, stops everything it started.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from mcu_emulator.runner import EmulatedBoard
from payload_ctrl.tools.demo import free_udp_port, stop_process
from sitl_scripts.ground_station import GroundStation

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


@dataclass
class ArmSystem:
    """Where a client connects, and what the relay lost (filled in at the end)."""

    port: int
    vehicle: bool
    loss: float
    log_stem: Path
    lost: dict[str, int] = field(default_factory=dict)

    @property
    def mavsdk_url(self) -> str:
        return f"udpout://127.0.0.1:{self.port}"

    @property
    def pymavlink_url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"


def _python(*args: str, **kw: object) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, *args], cwd=ROOT, env=ENV, text=True, **kw)  # type: ignore[call-overload, no-any-return]


@contextlib.contextmanager
def arm_system(
    tmp: Path, *, vehicle: bool = False, loss: float = 0.0, seed: int = 1, config: str = ""
) -> Iterator[ArmSystem]:
    """The process (and the vehicle and a relay dropping ``loss`` of packets each way)."""
    board = EmulatedBoard().start()
    started: list[subprocess.Popen[str]] = []
    relay: subprocess.Popen[str] | None = None
    try:
        ctl_port = free_udp_port()
        cfg = tmp / "payload-ctrl.toml"
        # an empty configuration file is refused (it looks cut short): defaults take none
        config_args = ["--config", str(cfg)] if config.strip() else []
        if config_args:
            cfg.write_text(config, encoding="utf-8")
        stem = tmp / "run"
        with open(tmp / "controller.err", "w", encoding="utf-8") as err:
            started.append(
                _python(
                    "-m",
                    "payload_ctrl.cli",
                    "run",
                    *config_args,
                    "--mavlink",
                    f"udpin:127.0.0.1:{ctl_port}",
                    "--board",
                    board.path,
                    "--log",
                    str(stem),
                    stderr=err,
                )
            )
        _wait_until_parked(ctl_port)
        port = ctl_port
        if vehicle:
            port = free_udp_port()
            with open(tmp / "vehicle.err", "w", encoding="utf-8") as err:
                started.append(
                    _python(
                        "-m",
                        "sitl_scripts.vehicle",
                        "--link",
                        f"udpout:127.0.0.1:{ctl_port}",
                        "--link",
                        f"udpin:127.0.0.1:{port}",
                        "--sway-deg",
                        "1",
                        stderr=err,
                    )
                )
        if loss > 0.0:
            relay = _python(
                "-m", "tests.mavlink.relay", "--to", str(port), "--dialect", "payload_ctrl",
                "--drop", str(loss), "--seed", str(seed),
                stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            )  # fmt: skip
            assert relay.stdout is not None
            line = relay.stdout.readline()
            assert line.startswith("READY"), line
            port = int(line.split()[1])
        system = ArmSystem(port, vehicle, loss, stem)
        yield system
        if relay is not None:
            system.lost = _relay_losses(relay)
            relay = None
    finally:
        if relay is not None:
            _relay_losses(relay)
        for proc in reversed(started):
            stop_process(proc)
        board.stop()


def _wait_until_parked(port: int) -> None:
    """Until the arm is up and parked, as a user waits before the first command."""
    gcs = GroundStation(f"udpout:127.0.0.1:{port}", sysid=253)
    try:
        gcs.wait_for_arm(timeout_s=20.0)
        gcs.wait_for_state("PARKED", timeout_s=20.0)
    finally:
        gcs.link.close()


def _relay_losses(relay: subprocess.Popen[str]) -> dict[str, int]:
    """Stop the relay; what it lost, by direction and message name."""
    try:
        out, _ = relay.communicate(timeout=5)
    except subprocess.TimeoutExpired:
        relay.kill()
        out, _ = relay.communicate()
    for line in out.splitlines():
        if line.startswith("LOST "):
            return dict(json.loads(line[5:]))
    return {}


def run_client(
    module: str, *args: str, timeout_s: float = 60.0
) -> subprocess.CompletedProcess[str]:
    """A client script to its end (its exit status tells whether it crashed)."""
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        cwd=ROOT,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )
