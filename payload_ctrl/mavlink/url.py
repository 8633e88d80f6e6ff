"""Checking a pymavlink connection string before anything is opened.

The forms ``MavlinkTransport`` takes: ``udpin:HOST:PORT`` / ``udp:HOST:PORT`` (listen),
``udpout:HOST:PORT``, ``udpbcast:HOST:PORT``, ``tcp:HOST:PORT``, ``tcpin:HOST:PORT``, and a serial
``DEVICE`` or ``DEVICE,BAUD``. A listening form may take port 0 (any free port).
"""

from __future__ import annotations

from payload_ctrl.errors import InvalidInputError

NETWORK_KINDS = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")
_LISTENING = frozenset({"udpin", "udp", "tcpin"})
BAUD_RANGE = (1200, 4_000_000)
"""Serial baud rates (bit/s) accepted for a MAVLink serial link."""


def check_mavlink_url(url: str) -> str:
    """``url`` unchanged when it is a connection string pymavlink can open; else
    InvalidInputError saying what is wrong with it and what form is expected."""
    if not url or url != url.strip() or any(ord(c) < 32 for c in url):
        raise InvalidInputError(f"{url!r} is empty or holds spaces or control characters")
    kind, sep, rest = url.partition(":")
    if sep and kind in NETWORK_KINDS:
        host, sep, port_text = rest.rpartition(":")
        if not sep or not host:
            raise InvalidInputError(f"{url!r}: expected {kind}:HOST:PORT")
        if not port_text.isdigit():
            raise InvalidInputError(f"{url!r}: port {port_text!r} is not a number")
        port = int(port_text)
        lowest = 0 if kind in _LISTENING else 1
        if not lowest <= port <= 65535:
            raise InvalidInputError(f"{url!r}: port {port} is outside {lowest}..65535")
        return url
    if sep and not url.startswith("/") and len(kind) > 1:
        known = ", ".join(f"{k}:" for k in NETWORK_KINDS)
        raise InvalidInputError(f"{url!r}: unknown kind {kind!r} (use {known} or DEVICE,BAUD)")
    device, comma, baud_text = url.rpartition(",")
    if not comma:
        return url
    if not device:
        raise InvalidInputError(f"{url!r}: expected DEVICE,BAUD")
    if not baud_text.isdigit() or not BAUD_RANGE[0] <= int(baud_text) <= BAUD_RANGE[1]:
        raise InvalidInputError(
            f"{url!r}: baud {baud_text!r} is not a whole number within"
            f" {BAUD_RANGE[0]}..{BAUD_RANGE[1]}"
        )
    return url
