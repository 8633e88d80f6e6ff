"""Senders that keep talking to a UDP port from their own addresses, in a background thread."""

from __future__ import annotations

import itertools
import socket
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from mavlink_defs.generated import payload_ctrl as dialect


@contextmanager
def steady_senders(
    port: int, own_hosts: bool, valid: int = 40, garbage: int = 24, rate_hz: float = 4.0
) -> Iterator[None]:
    """Senders that keep talking from their own ports while the block runs: ``valid`` ground
    station heartbeats (sysid 2..) at ``rate_hz`` / 2, ``garbage`` datagrams at ``rate_hz``;
    from two hosts (127.0.0.2 valid, 127.0.0.3 garbage) or each from a host of its own
    (``own_hosts``). A thread sends; what the controller sends them is left unread."""
    controller = ("127.0.0.1", port)
    senders: list[tuple[socket.socket, bytes, int]] = []
    for i in range(valid + garbage):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        kind = 2 if i < valid else 3
        s.bind((f"127.0.{kind}.{1 + i}" if own_hosts else f"127.0.0.{kind}", 0))
        if i < valid:
            mav = dialect.MAVLink(None, srcSystem=2 + i, srcComponent=190)
            data, every = bytes(mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav)), 2
        else:
            data, every = b"\x00 garbage %d" % i, 1
        senders.append((s, data, every))
    rounds = itertools.count()

    def send_round() -> None:
        n = next(rounds)
        for s, data, every in senders:
            if n % every == 0:
                s.sendto(data, controller)

    try:
        with repeated(send_round, 1.0 / rate_hz):
            yield
    finally:
        for s, _data, _every in senders:
            s.close()


@contextmanager
def repeated(action: Callable[[], None], period_s: float) -> Iterator[None]:
    """Run ``action`` at once, then every ``period_s``, in a thread while the block runs."""
    stop = threading.Event()

    def run() -> None:
        action()
        while not stop.wait(period_s):
            action()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
