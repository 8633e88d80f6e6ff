"""A ground station for the tests: pymavlink with the project's dialect over a UDP socket.

It speaks to the component (or to a relay in front of it) from its own sysid/compid, can sign,
replay and corrupt packets, and waits for answers with a deadline.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from typing import Any

from mavlink_defs.generated import payload_ctrl as dialect

NAN = float("nan")


class Gcs:
    """A UDP ground station at ``sysid``/``compid`` talking to ``127.0.0.1:port``."""

    def __init__(self, port: int, sysid: int = 255, compid: int = 190, key: bytes | None = None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.dest = ("127.0.0.1", port)
        self.mav = dialect.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.sent: list[bytes] = []
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = int((time.time() - 1_420_070_400) * 100_000)
            self.mav.signing.allow_unsigned_callback = lambda _mav, _msg_id: True
        self.seen: list[Any] = []

    def close(self) -> None:
        self.sock.close()

    # ---------------------------------------------------------------- sending

    def send(self, msg: Any) -> bytes:
        packet = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        self.send_raw(packet)
        return packet

    def send_raw(self, data: bytes) -> None:
        self.sent.append(data)
        self.sock.sendto(data, self.dest)

    def command_long(
        self,
        command: int,
        params: tuple[float, ...] = (),
        *,
        target: tuple[int, int] = (1, 50),
        confirmation: int = 0,
    ) -> bytes:
        p = (*params, *([0.0] * (7 - len(params))))
        return self.send(
            self.mav.command_long_encode(target[0], target[1], command, confirmation, *p)
        )

    def command_int(
        self,
        command: int,
        frame: int,
        params: tuple[float, float, float, float],
        x: int,
        y: int,
        z: float,
        *,
        target: tuple[int, int] = (1, 50),
    ) -> bytes:
        return self.send(
            self.mav.command_int_encode(
                target[0], target[1], frame, command, 0, 0, *params, x, y, z
            )
        )

    def heartbeat(self, mav_type: int = 6, autopilot: int = 8) -> bytes:
        return self.send(self.mav.heartbeat_encode(mav_type, autopilot, 0, 0, 4))

    # ---------------------------------------------------------------- receiving

    def poll(self, duration: float) -> list[Any]:
        """Everything received during ``duration`` seconds."""
        got: list[Any] = []
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline:
            got.extend(self._recv_once())
        return got

    def _recv_once(self) -> list[Any]:
        try:
            data = self.sock.recv(65536)
        except (TimeoutError, BlockingIOError):
            return []
        msgs = self.mav.parse_buffer(data) or []
        good = [m for m in msgs if m.get_type() not in ("BAD_DATA",)]
        self.seen.extend(good)
        return good

    def wait(self, predicate: Callable[[Any], bool], timeout: float = 2.0) -> Any:
        """The first message matching ``predicate`` (raises AssertionError on timeout)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for msg in self._recv_once():
                if predicate(msg):
                    return msg
        raise AssertionError(f"no matching message within {timeout:.1f} s")

    def acks(self, command: int, until_final: bool = True, timeout: float = 2.0) -> list[Any]:
        """COMMAND_ACKs for ``command`` addressed to us, up to the first final one."""
        out: list[Any] = []
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for msg in self._recv_once():
                if (
                    msg.get_type() == "COMMAND_ACK"
                    and msg.command == command
                    and msg.target_system == self.mav.srcSystem
                    and msg.target_component == self.mav.srcComponent
                ):
                    out.append(msg)
                    if not until_final or msg.result != 5:
                        return out
        if until_final:
            raise AssertionError(f"no final ACK for {command}: {[m.result for m in out]}")
        return out

    def texts(self, duration: float) -> list[str]:
        return [m.text for m in self.poll(duration) if m.get_type() == "STATUSTEXT"]
