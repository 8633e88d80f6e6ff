"""The whole system as real processes, for the end-to-end tests.

``RunningSystem`` starts the emulated board (``python -m mcu_emulator`` on a pty, reached through
a symlink so a restarted board is found at the same path), the simulated vehicle and the
controller (``python -m payload_ctrl.cli run``), all on loopback UDP ports picked free, and keeps
each process's stderr in a file for failure messages. ``Station`` is the scripted ground station
of ``sitl_scripts`` with every packet it sends and receives kept. ``Observer`` is a direct link to
the controller's own UDP port (as mavlink-router would give), decoding the dialect's
PAYLOAD_ARM_STATUS, which the vehicle does not route.
"""

from __future__ import annotations

import math
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.recording import FROM_BOARD, TO_BOARD, read_board_log, read_tlog
from payload_ctrl.board.framing import BacaDecoder, Message, Rejected
from payload_ctrl.board.protocol import (
    COMMAND_IDS,
    REPORT_IDS,
    ArmCommand,
    MagnetCommand,
    MagnetOp,
    ParkCommand,
)
from payload_ctrl.tools.demo import free_udp_port
from sitl_scripts.ground_station import GroundStation

CONFIG_TOML = """\
[log]
flush_interval_s = 0.1
"""
"""The controller's configuration in the tests: defaults, recording flushed every 0.1 s."""

ARM_COMPID = 50


def wait_for(
    what: str, condition: Callable[[], Any], timeout_s: float, poll: Callable[[], object]
) -> Any:
    """Call ``poll`` until ``condition()`` is truthy; return it, or fail saying ``what``."""
    end = time.monotonic() + timeout_s
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        poll()


@dataclass
class Child:
    """One process of the system and the file its stderr goes to."""

    name: str
    args: list[str]
    stderr_path: Path
    proc: subprocess.Popen[str] | None = None

    def start(self) -> subprocess.Popen[str]:
        with open(self.stderr_path, "a", encoding="utf-8") as err:
            self.proc = subprocess.Popen(
                self.args,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=err,
                text=True,
            )
        return self.proc

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 5.0) -> int | None:
        """Signal the process (SIGTERM, then SIGKILL after ``timeout_s``); its exit code."""
        proc = self.proc
        if proc is None:
            return None
        if proc.poll() is None:
            proc.send_signal(sig)
            try:
                proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()
        return proc.returncode

    def stderr(self) -> str:
        return self.stderr_path.read_text(encoding="utf-8", errors="replace")


class RunningSystem:
    """Emulator, vehicle and controller on a pty and loopback UDP; ``close`` always ends them.

    Parameters
    ----------
    folder:
        Where the recording, the configuration, the board's state file and the stderr logs go.
    board_flags:
        Extra ``python -m mcu_emulator`` flags (faults).
    config_toml:
        The controller's configuration file's text.
    vehicle_flags:
        Extra ``python -m sitl_scripts.vehicle`` flags (``--autopilot px4``, ``--start ground``).
    vision_flags:
        When given, a vision source (``python -m sitl_scripts.vision``) with these flags runs
        too, hearing the vehicle on its second ground-station link.
    """

    def __init__(
        self,
        folder: Path,
        board_flags: tuple[str, ...] = (),
        config_toml: str = CONFIG_TOML,
        vehicle_flags: tuple[str, ...] = (),
        vision_flags: tuple[str, ...] | None = None,
    ) -> None:
        self.folder = folder
        folder.mkdir(parents=True, exist_ok=True)
        py = sys.executable
        self.board_path = folder / "board-pty"
        self.board_state = folder / "board-state.json"
        self.stem = folder / "rec"
        config = folder / "payload-ctrl.toml"
        config.write_text(config_toml, encoding="utf-8")
        self.companion_port = free_udp_port()
        self.gcs_port = free_udp_port()
        self.gcs2_port = free_udp_port()
        self.gcs3_port = free_udp_port()
        """A third ground-station link (a mission client beside the scripted station)."""
        self.board = Child(
            "emulator",
            [
                py, "-m", "mcu_emulator", "--start-parked",
                "--link", str(self.board_path), "--state", str(self.board_state),
                *board_flags,
            ],
            folder / "emulator.stderr",
        )  # fmt: skip
        self.controller = Child(
            "controller",
            [
                py, "-m", "payload_ctrl.cli", "run", "--config", str(config),
                "--mavlink", f"udpin:127.0.0.1:{self.companion_port}",
                "--board", str(self.board_path), "--log", str(self.stem),
            ],
            folder / "controller.stderr",
        )  # fmt: skip
        self.vehicle = Child(
            "vehicle",
            [
                py, "-m", "sitl_scripts.vehicle", "--sway-deg", "3",
                "--link", f"udpout:127.0.0.1:{self.companion_port}",
                "--link", f"udpin:127.0.0.1:{self.gcs_port}",
                "--link", f"udpin:127.0.0.1:{self.gcs2_port}",
                "--link", f"udpin:127.0.0.1:{self.gcs3_port}",
                *vehicle_flags,
            ],
            folder / "vehicle.stderr",
        )  # fmt: skip
        self.children = [self.board, self.controller, self.vehicle]
        self.vision: Child | None = None
        if vision_flags is not None:
            vision = self.vision = Child(
                "vision",
                [
                    py, "-m", "sitl_scripts.vision",
                    "--vehicle", f"udpout:127.0.0.1:{self.gcs2_port}",
                    "--arm", f"127.0.0.1:{self.companion_port}",
                    *vision_flags,
                ],
                folder / "vision.stderr",
            )  # fmt: skip
            self.children.append(vision)
        self._stations: list[Station] = []
        self.gcs: Station | None = None
        """The ground station on the vehicle's first link, once made."""
        self._observers: list[Observer] = []

    @property
    def tlog(self) -> Path:
        return self.stem.with_suffix(".tlog")

    @property
    def board_log(self) -> Path:
        return self.stem.with_suffix(".board")

    def start(self) -> RunningSystem:
        self.start_board()
        self.controller.start()
        self.vehicle.start()
        if self.vision is not None:
            self.vision.start()
        return self

    def start_board(self, extra_flags: tuple[str, ...] = ()) -> None:
        """(Re)start the emulator and wait until its pty link is in place."""
        args = self.board.args
        self.board.args = args + list(extra_flags)
        proc = self.board.start()
        self.board.args = args
        assert proc.stdout is not None
        printed = proc.stdout.readline().strip()
        assert printed == str(self.board_path), f"emulator printed {printed!r}"

    def restart_controller(self, sig: int = signal.SIGKILL) -> None:
        """Stop the controller with ``sig`` (default: at once, no clean-up) and start it again."""
        self.controller.stop(sig)
        self.controller.start()

    def kill_board(self) -> None:
        """The board vanishes at once (SIGKILL: no clean-up, the pty just closes)."""
        self.board.stop(signal.SIGKILL)
        self.board_path.unlink(missing_ok=True)

    def station(self, sysid: int = 255, compid: int = 190, second_link: bool = False) -> Station:
        """A ground station on the vehicle's first (or second) ground-station link."""
        port = self.gcs2_port if second_link else self.gcs_port
        s = Station(f"udpout:127.0.0.1:{port}", sysid, compid)
        self._stations.append(s)
        return s

    def observer(self) -> Observer:
        """A direct link to the controller's UDP port."""
        o = Observer(self.companion_port)
        self._observers.append(o)
        return o

    def check_alive(self, *names: str) -> None:
        """Fail (with every stderr) unless the named processes (default: all) still run."""
        dead = [c.name for c in self.children if not c.alive and (not names or c.name in names)]
        assert not dead, f"process(es) ended: {dead}\n{self.diagnostics()}"

    def diagnostics(self) -> str:
        """The tail of every process's stderr, for a failure message."""
        parts = []
        for c in self.children:
            code = c.proc.poll() if c.proc is not None else "not started"
            tail = "\n".join(c.stderr().splitlines()[-25:])
            parts.append(f"--- {c.name} (exit {code}) stderr:\n{tail}")
        return "\n".join(parts)

    def close(self) -> None:
        """Close the links, stop every process (SIGTERM, then SIGKILL)."""
        for s in self._stations:
            s.close()
        for o in self._observers:
            o.close()
        for c in reversed(self.children):
            c.stop()
        if self.vision is not None and self.vision not in self.children:
            self.vision.stop()  # a subclass may list its children without it
        self.board_path.unlink(missing_ok=True)

    # ---------------------------------------------------------------- the recording

    def recorded_packets(self) -> list[bytes]:
        """Every MAVLink packet in the .tlog, in order."""
        return [packet for _, packet in read_tlog(self.tlog)]

    def recorded_board(self) -> list[tuple[float, int, Message]]:
        """(Unix time s, direction, message) of every board frame in the .board file.

        The file holds the bytes as written and read; frames read damaged are left out here
        (``damaged_board_frames`` counts them), frames written must all decode.
        """
        out: list[tuple[float, int, Message]] = []
        to_board, from_board = BacaDecoder(COMMAND_IDS), BacaDecoder(REPORT_IDS)
        for rec in read_board_log(self.board_log):
            assert rec.direction in (TO_BOARD, FROM_BOARD)
            decoder = to_board if rec.direction == TO_BOARD else from_board
            for item in decoder.feed(rec.data):
                if isinstance(item, Rejected):
                    assert rec.direction == FROM_BOARD, f"a frame written does not decode: {item}"
                    continue
                out.append((rec.time_us / 1e6, rec.direction, item))
        return out

    def damaged_board_frames(self) -> int:
        """Frames read from the board, as recorded, that do not decode (bad checksum etc.)."""
        decoder = BacaDecoder(REPORT_IDS)
        for rec in read_board_log(self.board_log):
            if rec.direction == FROM_BOARD:
                decoder.feed(rec.data)
        return decoder.counters.dropped

    def commands_sent_between(self, t0: float, t1: float) -> list[Message]:
        """Board commands recorded between Unix times ``t0`` and ``t1`` (s)."""
        return [m for t, d, m in self.recorded_board() if d == TO_BOARD and t0 <= t <= t1]

    def board_recorded_up_to(self, unix_s: float) -> bool:
        """Whether the .board file already holds a board status later than ``unix_s``."""
        return any(t > unix_s and d == FROM_BOARD for t, d, _ in self.recorded_board())

    def assert_recorded(self, station: Station, timeout_s: float = 3.0) -> None:
        """Every COMMAND_LONG ``station`` sent and every COMMAND_ACK it got are in the .tlog."""
        wanted = station.command_packets()
        assert wanted, "the station exchanged no commands"

        def missing() -> list[bytes]:
            have = set(self.recorded_packets())
            return [p for p in wanted if p not in have]

        wait_for(
            "the .tlog to hold every command and ACK",
            lambda: not missing(),
            timeout_s,
            lambda: time.sleep(0.05),
        )


def magnet_ops(messages: list[Message]) -> list[MagnetOp]:
    """The magnet action of each board command."""
    ops = []
    for m in messages:
        if isinstance(m, ArmCommand):
            ops.append(m.magnet)
        elif isinstance(m, MagnetCommand):
            ops.append(m.action)
        elif isinstance(m, ParkCommand):
            ops.append(MagnetOp.KEEP)
    return ops


class Station(GroundStation):
    """The scripted ground station, keeping every message it sends and receives."""

    def __init__(self, url: str, sysid: int = 255, compid: int = 190) -> None:
        super().__init__(url, sysid, compid)
        self.sent: list[Any] = []
        self.received: list[Any] = []
        self.link.mav.set_send_callback(self.sent.append)

    def _observe(self, msg: Any) -> None:
        self.received.append(msg)
        super()._observe(msg)

    def last(self, name: str, **fields: Any) -> Any:
        """The latest received message of type ``name`` whose fields match, or None."""
        for msg in reversed(self.received):
            if msg.get_type() == name and all(getattr(msg, k) == v for k, v in fields.items()):
                return msg
        return None

    def ack(self, command: int) -> Any:
        """The latest final (not IN_PROGRESS) COMMAND_ACK for ``command``."""
        for msg in reversed(self.received):
            if msg.get_type() == "COMMAND_ACK" and msg.command == command and msg.result != 5:
                return msg
        return None

    def received_since(self, before: int, msg: Any) -> bool:
        """Whether ``msg`` itself is among the messages received after the first ``before``
        (by identity: pymavlink's messages compare equal by content, seq included, and a
        restarted sender repeats its seqs)."""
        return any(m is msg for m in self.received[before:])

    def run(self, name: str, command: int, params: tuple[float, ...]) -> Any:
        """Send a command as ``command`` does and return its final COMMAND_ACK (None: none)."""
        before = len(self.received)
        result = self.command(name, command, params, timeout_s=8.0)
        if result < 0:
            return None
        ack = self.ack(command)
        assert ack is not None and self.received_since(before, ack)
        return ack

    def mirrored(self, name: str) -> Any:
        """The latest mirror message (NAMED_VALUE_INT or DEBUG_VECT) called ``name``."""
        for msg in reversed(self.received):
            if msg.get_type() in ("NAMED_VALUE_INT", "DEBUG_VECT") and msg.name == name:
                return msg
        return None

    def command_packets(self) -> list[bytes]:
        """The raw bytes of every COMMAND_LONG sent to the arm and COMMAND_ACK it answered."""
        out = [
            bytes(m.get_msgbuf())
            for m in self.sent
            if m.get_type() == "COMMAND_LONG" and m.target_component == ARM_COMPID
        ]
        out += [
            bytes(m.get_msgbuf())
            for m in self.received
            if m.get_type() == "COMMAND_ACK" and m.get_srcComponent() == ARM_COMPID
        ]
        return out

    def close(self) -> None:
        self.link.close()


@dataclass
class Observer:
    """A direct UDP link to the controller (sysid 254, compid 191), decoding the dialect."""

    port: int
    statuses: list[Any] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)
    sock: socket.socket = field(init=False)
    mav: Any = field(init=False)
    _next_heartbeat: float = 0.0

    def __post_init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = dialect.MAVLink(None, srcSystem=254, srcComponent=191)
        self.mav.robust_parsing = True

    def send(self, data: bytes) -> None:
        """Send raw bytes to the controller's port as one datagram."""
        self.sock.sendto(data, ("127.0.0.1", self.port))

    def pump(self, seconds: float = 0.02) -> None:
        """Heartbeat once a second (so the controller answers us) and read what came."""
        end = time.monotonic() + seconds
        while True:
            if time.monotonic() >= self._next_heartbeat:
                self._next_heartbeat = time.monotonic() + 1.0
                self.send(self.mav.heartbeat_encode(6, 8, 0, 0, 4).pack(self.mav))
            try:
                data = self.sock.recv(65536)
            except BlockingIOError:
                if time.monotonic() >= end:
                    return
                time.sleep(0.002)
                continue
            for msg in self.mav.parse_buffer(data) or []:
                if msg.get_type() == "PAYLOAD_ARM_STATUS":
                    self.statuses.append(msg)
                elif msg.get_type() == "STATUSTEXT":
                    self.texts.append(msg.text)

    def fresh_status(self, timeout_s: float = 3.0) -> Any:
        """The first PAYLOAD_ARM_STATUS that arrives from now on (the backlog read first)."""
        self.pump(0.0)
        n = len(self.statuses)
        wait_for("a PAYLOAD_ARM_STATUS", lambda: len(self.statuses) > n, timeout_s, self.pump)
        return self.statuses[-1]

    def wait_status(self, what: str, ok: Callable[[Any], bool], timeout_s: float) -> Any:
        """Pump until a status sent from now on satisfies ``ok``; return it."""
        self.pump(0.0)
        n = len(self.statuses)

        def found() -> Any:
            return next((s for s in self.statuses[n:] if ok(s)), None)

        return wait_for(what, found, timeout_s, self.pump)

    def statuses_since(self, n: int) -> Iterator[Any]:
        return iter(self.statuses[n:])

    def close(self) -> None:
        self.sock.close()


def joints_close(a: Any, b: Any, tol_rad: float = math.radians(0.6)) -> bool:
    """Whether two joint triples agree within ``tol_rad`` (about two servo ticks)."""
    return all(abs(x - y) <= tol_rad for x, y in zip(a, b, strict=True))
