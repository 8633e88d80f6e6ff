"""The real process with the emulated board, as real clients meet it (tests only).

``arm_system(tmp, vehicle=..., loss=...)`` starts ``payload-ctrl run`` on a pty board and, in
front of it, optionally the simulated vehicle (an ArduPilot stand-in that routes and drops the
dialect's messages; its sway and a steady lean can be set, and a third link opened for another
component) and a lossy relay; it yields where a client connects (a UDP port on 127.0.0.1), the
controller's own port and the board, and, at the end, stops everything it started.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import common

from mcu_emulator.runner import EmulatedBoard
from payload_ctrl.config import default_config
from payload_ctrl.kinematics.forward import forward
from payload_ctrl.tools.demo import free_udp_port, stop_process
from payload_ctrl.vectors import Vec3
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
    board: EmulatedBoard
    direct_port: int
    """The controller's own ``udpin`` port (a direct link beside the vehicle's)."""
    side_port: int | None = None
    """The vehicle's third link (``udpin``), for another component; None without one."""
    lost: dict[str, int] = field(default_factory=dict)

    @property
    def mavsdk_url(self) -> str:
        return f"udpout://127.0.0.1:{self.port}"

    @property
    def pymavlink_url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    @property
    def direct_url(self) -> str:
        """A pymavlink URL straight to the controller (PAYLOAD_ARM_STATUS, no autopilot)."""
        return f"udpout:127.0.0.1:{self.direct_port}"

    def magnet_m(self) -> Vec3:
        """Where the emulated servos hold the magnet (m, arm base frame), from their ticks."""
        arm = default_config().to_arm_model()
        ticks = self.board.servo_ticks()
        q = tuple(j.tick_to_angle(t) for j, t in zip(arm.joints, ticks, strict=True))
        return forward(arm, (q[0], q[1], q[2])).end_effector

    def still(self, timeout_s: float = 8.0, calm_s: float = 0.3) -> Vec3:
        """Where the magnet is once the servos have not moved it by 0.3 mm for ``calm_s``."""
        deadline = time.monotonic() + timeout_s
        calm_since, last = time.monotonic(), self.magnet_m()
        while time.monotonic() < deadline:
            time.sleep(0.05)
            now = self.magnet_m()
            if math.dist(now, last) > 3e-4:
                calm_since, last = time.monotonic(), now
            elif time.monotonic() - calm_since >= calm_s:
                return now
        raise AssertionError(f"the servos did not settle within {timeout_s} s")

    def moved_away(self, start: Vec3, by_m: float, timeout_s: float = 5.0) -> None:
        """Until the magnet is ``by_m`` from ``start`` (AssertionError after the timeout)."""
        deadline = time.monotonic() + timeout_s
        while math.dist(self.magnet_m(), start) < by_m:
            assert time.monotonic() < deadline, f"the magnet did not move {by_m * 1000:.0f} mm"
            time.sleep(0.01)

    def stop_during_moves(
        self,
        start_move: Callable[[], None],
        stop: Callable[[], None],
        park: Callable[[], None],
        trials: int = 4,
    ) -> None:
        """``trials`` times from the parking pose: a long move (down 40 mm: the elbow turns
        over, about 1.8 s) stopped once it is 5 mm on its way; each time the servos must stop
        well short of the goal, then park."""
        for _ in range(trials):
            start = self.still()
            goal = (start[0], start[1], start[2] + 0.04)
            start_move()
            self.moved_away(start, 0.005)
            stop()
            stopped = self.still(timeout_s=3.0)
            assert math.dist(stopped, goal) > 0.01, "the arm went on to its goal: no STOP"
            park()
            assert math.dist(self.still(), start) < 0.003


def _python(*args: str, **kw: object) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, *args], cwd=ROOT, env=ENV, text=True, **kw)  # type: ignore[call-overload, no-any-return]


@contextlib.contextmanager
def arm_system(
    tmp: Path,
    *,
    vehicle: bool = False,
    loss: float = 0.0,
    seed: int = 1,
    config: str = "",
    sway_deg: float = 1.0,
    lean_deg: tuple[float, float] = (0.0, 0.0),
    side_link: bool = False,
) -> Iterator[ArmSystem]:
    """The process (and the vehicle, swaying ``sway_deg`` around a steady ``lean_deg`` roll and
    pitch, with a ``side_link``; and a relay dropping ``loss`` of packets each way)."""
    board = EmulatedBoard().start()
    started: list[subprocess.Popen[str]] = []
    relay: subprocess.Popen[str] | None = None
    try:
        cfg = tmp / "payload-ctrl.toml"
        # an empty configuration file is refused (it looks cut short): defaults take none
        config_args = ["--config", str(cfg)] if config.strip() else []
        if config_args:
            cfg.write_text(config, encoding="utf-8")
        stem = tmp / "run"
        args = [*config_args, "--board", board.path, "--log", str(stem)]
        ctl_port = _start_controller(args, tmp / "controller.err", started)
        port = ctl_port
        side_port = None
        if vehicle:
            port = free_udp_port()
            links = ["--link", f"udpout:127.0.0.1:{ctl_port}", "--link", f"udpin:127.0.0.1:{port}"]
            if side_link:
                side_port = free_udp_port()
                links += ["--link", f"udpin:127.0.0.1:{side_port}"]
            lean = f"{lean_deg[0]},{lean_deg[1]}"
            vehicle_args = [*links, "--sway-deg", str(sway_deg), "--lean-deg", lean]
            with open(tmp / "vehicle.err", "w", encoding="utf-8") as err:
                started.append(_python("-m", "sitl_scripts.vehicle", *vehicle_args, stderr=err))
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
        system = ArmSystem(port, vehicle, loss, stem, board, ctl_port, side_port)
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


STARTUP_S = 40.0
"""How long the controller may take to come up and park (s): a wait, not a bound (1.5 s on an
idle machine, 1.7 s beside two busy loops)."""

PORT_TRIES = 3
"""How many free ports the controller is started on before the set-up fails: a port free when
chosen can be taken (by another test's ephemeral socket) before the controller binds it."""


def _start_controller(args: list[str], err_path: Path, started: list[subprocess.Popen[str]]) -> int:
    """``payload-ctrl run ARGS`` on a free UDP port, up and parked; the port."""
    for _ in range(PORT_TRIES):
        port = free_udp_port()
        with open(err_path, "w", encoding="utf-8") as err:
            proc = _python(
                "-m", "payload_ctrl.cli", "run", *args, "--mavlink", f"udpin:127.0.0.1:{port}",
                stderr=err,
            )  # fmt: skip
        started.append(proc)
        try:
            _wait_until_parked(port, proc)
            return port
        except TimeoutError as exc:
            said = err_path.read_text(encoding="utf-8", errors="replace")
            if proc.poll() is None or "Address already in use" not in said:
                raise TimeoutError(f"{exc}; the controller's stderr: {said[-2000:]!r}") from exc
    raise TimeoutError(f"the controller found no free port in {PORT_TRIES} tries")


def _wait_until_parked(port: int, proc: subprocess.Popen[str]) -> None:
    """Until the arm is up and parked, as a user waits before the first command; TimeoutError
    at once if the controller exits."""
    gcs = GroundStation(f"udpout:127.0.0.1:{port}", sysid=253)
    end = time.monotonic() + STARTUP_S
    try:
        while gcs.target is None or gcs.arm_state != "PARKED":
            if proc.poll() is not None:
                raise TimeoutError(f"the controller exited ({proc.returncode})")
            if time.monotonic() > end:
                heard = "no arm heartbeat" if gcs.target is None else f"arm {gcs.arm_state}"
                raise TimeoutError(f"not up and parked in {STARTUP_S} s ({heard})")
            gcs.pump(0.1)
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


class OtherGripper:
    """Another gripper (a second arm, or anyone) on a UDP port: a HEARTBEAT of type GRIPPER,
    autopilot INVALID, every ``period_s`` from ``address``, and a record of every COMMAND_LONG
    it hears addressed to it. A thread on a real socket; ``close`` ends it."""

    def __init__(self, port: int, address: tuple[int, int] = (2, 50), period_s: float = 1.0):
        self.address = address
        self.period_s = period_s
        self.to_it: list[tuple[int, int]] = []
        """(command, confirmation) of each COMMAND_LONG addressed to it."""
        self.heartbeats = 0
        self._mav = common.MAVLink(None, srcSystem=address[0], srcComponent=address[1])
        self._parser = common.MAVLink(None)
        self._parser.robust_parsing = True
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", 0))
        self._sock.settimeout(0.05)
        self._peer = ("127.0.0.1", port)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_beat = 0.0
        while not self._stop.is_set():
            if time.monotonic() >= next_beat:
                beat = self._mav.heartbeat_encode(48, 8, 0, 0, 3)  # GRIPPER, INVALID, STANDBY
                self._sock.sendto(beat.pack(self._mav), self._peer)
                self.heartbeats += 1
                next_beat = time.monotonic() + self.period_s
            try:
                data = self._sock.recv(65536)
            except TimeoutError:
                continue
            for msg in self._parser.parse_buffer(data) or []:
                to = (getattr(msg, "target_system", 0), getattr(msg, "target_component", 0))
                if msg.get_type() == "COMMAND_LONG" and to == self.address:
                    self.to_it.append((msg.command, msg.confirmation))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._sock.close()


@contextlib.contextmanager
def arm_and_another_gripper(tmp: Path) -> Iterator[tuple[ArmSystem, Callable[[], OtherGripper]]]:
    """The arm through the vehicle, and a way to start another gripper (2/50) beating at 1 Hz
    on the vehicle's third link (once the ground tool under test has bound to the arm)."""
    started: list[OtherGripper] = []
    with arm_system(tmp, vehicle=True, side_link=True) as arm:

        def start_other() -> OtherGripper:
            assert arm.side_port is not None
            started.append(OtherGripper(arm.side_port))
            return started[-1]

        try:
            yield arm, start_other
        finally:
            for other in started:
                other.close()
