"""A PayloadProcess on a real pty and a real UDP port, driven by hand until the arm is parked."""

from __future__ import annotations

import contextlib
import os
import socket
import time
import tty
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mavlink_defs.generated import payload_ctrl as dialect
from mcu_emulator.firmware import FirmwareConfig
from payload_ctrl.app.ports import Endpoints
from payload_ctrl.app.process import PayloadProcess
from payload_ctrl.board.framing import BacaDecoder, encode
from payload_ctrl.board.protocol import (
    COMMAND_IDS,
    NO_SERVO_ID,
    ArmCommand,
    MagnetReport,
    StatusBits,
)
from payload_ctrl.board.reports import InfoReport, ServoInfo, ServoReport, StatusReport
from payload_ctrl.config import load_config
from payload_ctrl.core.events import NO_SEQ
from payload_ctrl.core.identity import AX12A_MODEL
from payload_ctrl.tools.demo import free_udp_port


@dataclass
class Parked:
    """The process, the board's end of its pty, and a ground station socket."""

    process: PayloadProcess
    master: int
    port: int
    sock: socket.socket
    mav: dialect.MAVLink
    decoder: BacaDecoder
    frames: list[object]
    """Every frame the process wrote to the board, as read by ``step_until``."""

    def send_move(self, x: float, y: float, z: float) -> None:
        """COMMAND_LONG MAV_CMD_PAYLOAD_MOVE (BODY_FRD) to the process, from sysid 255."""
        move = self.mav.command_long_encode(1, 50, 47100, 0, 12, 0, 0, 0, x, y, z)
        self.sock.sendto(move.pack(self.mav), ("127.0.0.1", self.port))

    def step_until(self, done: Callable[[], bool], timeout_s: float = 3.0) -> bool:
        """Step the process every 5 ms, reading the board's end into ``frames``, until
        ``done()`` (True) or the timeout (False)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            time.sleep(0.005)
            self.process.step(time.monotonic())
            with contextlib.suppress(BlockingIOError):
                self.frames += self.decoder.feed(os.read(self.master, 4096))
            if done():
                return True
        return False

    def received(self) -> list[Any]:
        """MAVLink messages that reached the ground station socket since the last call."""
        out: list[Any] = []
        while True:
            try:
                data = self.sock.recv(65536)
            except BlockingIOError:
                return out
            out += [m for m in self.mav.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]

    def heartbeat(self) -> None:
        """A ground station HEARTBEAT to the process (it answers senders it has heard)."""
        self.sock.sendto(
            self.mav.heartbeat_encode(6, 8, 0, 0, 4).pack(self.mav), ("127.0.0.1", self.port)
        )

    def param_set(self, name: str, value: float) -> None:
        """PARAM_SET ``name`` (REAL32) to the process, from sysid 255."""
        msg = self.mav.param_set_encode(1, 50, name.encode(), value, 9)
        self.sock.sendto(msg.pack(self.mav), ("127.0.0.1", self.port))

    def arm_commands(self) -> list[ArmCommand]:
        """The ARM_COMMAND frames among ``frames``."""
        return [f for f in self.frames if isinstance(f, ArmCommand)]


def status_at(ticks: tuple[int, int, int], last_seq: int = NO_SEQ) -> bytes:
    """A STATUS frame of a booted board, the servos at rest at ``ticks``."""
    return encode(
        StatusReport(
            last_seq, 1, StatusBits.NONE, MagnetReport.OFF, (False,) * 3, 120, 0,
            tuple(ServoReport(t) for t in ticks),  # type: ignore[arg-type]
        )
    )  # fmt: skip


def healthy_info(servo_ids: tuple[int, int, int] = (1, 2, 3)) -> bytes:
    """The INFO frame of a board driving AX-12As at ``servo_ids`` (joints 1..3): what the
    controller waits for before anything moves."""
    servos = tuple(ServoInfo(i, AX12A_MODEL, 24, 1023, 1023) for i in servo_ids)
    return encode(InfoReport((1, 1, 0), 0, NO_SERVO_ID, servos))  # type: ignore[arg-type]


def park_status() -> bytes:
    """A STATUS frame of a booted board with the arm at the park pose."""
    return status_at(FirmwareConfig.for_arm().park_ticks)


def arrived_status(command: ArmCommand) -> bytes:
    """The STATUS frame of a board whose servos reached ``command``'s goals."""
    return status_at(command.goal_ticks, command.seq)


@contextlib.contextmanager
def parked_process(
    tmp_path: Path, config_path: Path | None = None, **kwargs: object
) -> Iterator[Parked]:
    """A recording process (``tmp_path / "rec"``) whose board reported the park pose.

    With ``config_path`` the process runs on that file (parameter changes are saved to it).
    """
    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    port = free_udp_port()
    process = PayloadProcess(
        load_config(config_path),
        config_path,
        Endpoints(f"udpin:127.0.0.1:{port}", os.ttyname(slave), tmp_path / "rec"),
        **kwargs,  # type: ignore[arg-type]
    )
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)
    mav = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    parked = Parked(process, master, port, sock, mav, BacaDecoder(COMMAND_IDS), [])
    status = park_status()
    try:
        end = time.monotonic() + 3.0
        while process.core.arm_state.name != "PARKED" and time.monotonic() < end:
            os.write(master, status + healthy_info())
            time.sleep(0.01)
            process.step(time.monotonic())
        assert process.core.arm_state.name == "PARKED"
        yield parked
    finally:
        process.close()
        sock.close()
        os.close(master)
        os.close(slave)
