"""A scripted MAVLink peer on a loopback UDP socket, served by a thread while in a ``with``."""

from __future__ import annotations

import socket
import threading
from typing import Self


class LoopbackPeer:
    """Serves its socket in ``_run`` (until ``_stop`` is set) from ``with`` to its end; ``url``
    is the pymavlink address a client reaches it at."""

    def __init__(self, recv_timeout_s: float) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(recv_timeout_s)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run)

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.sock.getsockname()[1]}"

    def __enter__(self) -> Self:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        self._thread.join()
        self.sock.close()

    def _run(self) -> None:
        raise NotImplementedError
