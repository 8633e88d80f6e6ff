"""The thin I/O edge of MAVLink: raw bytes over a connection string, no parsing, no state."""

from __future__ import annotations

from typing import Any

from pymavlink import mavutil

from payload_ctrl.errors import ConfigError, PortOpenError
from payload_ctrl.mavlink.udp_server import PeerTable, UdpServer


class MavlinkTransport:
    """Raw MAVLink bytes over a connection string; no parsing, no state.

    Parameters
    ----------
    url
        As pymavlink users know them: ``udpin:HOST:PORT`` (listen; replies go to the peers of a
        bounded, expiring table: :mod:`payload_ctrl.mavlink.udp_server`), ``udpout:HOST:PORT``,
        ``tcp:HOST:PORT``, ``tcpin:HOST:PORT``, or a serial ``DEVICE,BAUD`` (pymavlink's).
    """

    _READ_SIZE = 4096

    def __init__(self, url: str) -> None:
        self.url = url
        self.is_datagram = url.startswith(("udpin:", "udpout:", "udp:", "udpbcast:"))
        kwargs: dict[str, Any] = {}
        device = url
        if "," in url and not url.startswith(("udp", "tcp")):
            device, _, baud = url.rpartition(",")
            if not baud.isdigit():
                raise ConfigError(f"serial MAVLink url {url!r}: baud rate must be a number")
            kwargs["baud"] = int(baud)
        self.peer_table: PeerTable | None = None
        """The UDP server's peers (``udpin:``); None for other connections."""
        try:
            if url.startswith(("udpin:", "udp:")):
                server = UdpServer(url.partition(":")[2])
                self.peer_table = server.table
                self._conn: Any = server
            else:
                self._conn = mavutil.mavlink_connection(device, **kwargs)
        except (OSError, ValueError) as exc:
            raise PortOpenError(f"cannot open MAVLink url {url!r}: {exc}") from exc

    def fileno(self) -> int | None:
        """The descriptor to wait on (select/poll), or None when there is none yet."""
        fd = self._conn.fd
        return None if fd is None else int(fd)

    def local_port(self) -> int | None:
        """The local port a UDP or TCP-listening transport is bound to (useful with port 0)."""
        sock: Any = getattr(self._conn, "listen", None) or getattr(self._conn, "port", None)
        try:
            return int(sock.getsockname()[1])
        except (AttributeError, OSError, TypeError, IndexError):
            return None

    def recv(self) -> bytes:
        """Whatever has arrived (one datagram for UDP); empty when nothing is waiting."""
        data = self._conn.recv(self._READ_SIZE)
        return bytes(data) if data else b""

    def send(self, packet: bytes) -> None:
        """Send one packet (UDP server mode: to every peer in the table)."""
        self._conn.write(packet)

    def close(self) -> None:
        """Close the connection."""
        self._conn.close()
