"""The ``udpin`` server: one UDP socket, and a bounded table of the peers it answers.

pymavlink's ``udpin`` keeps every address it ever heard and sends each packet to all of them, so
20,000 one-shot senders cost 20,000 ``sendto`` per packet for good. Here a peer is kept only
while it keeps talking, and the table is bounded (:class:`PeerTable`):

- A **known** peer sent a whole MAVLink packet of a message the dialect knows, with a correct
  CRC and a sysid of 1-255 (the autopilot, a ground station, a router). Up to ``known_capacity``
  (32) are kept; each expires ``known_expiry_s`` (20 s) after it was last heard. A newcomer never
  pushes out a known peer heard within ``keep_s`` (2 s): the autopilot and the ground station,
  which send every second or faster, keep their places under any flood.
- Any other sender (garbage, an unknown message, a bad CRC) is **new**: up to ``new_capacity``
  (16), least recently heard pushed out first, each expiring after ``new_expiry_s`` (5 s). A valid
  sender that finds the known table full of active peers waits here too.

Packets go to every peer in the table (at most 48 ``sendto``), known ones first. What the table
did is counted in :class:`PeerCounters`.
"""

from __future__ import annotations

import errno
import socket
import time
from collections import OrderedDict
from dataclasses import dataclass

from payload_ctrl.mavlink.lean import sender_sysid

Address = tuple[str, int]
"""A UDP peer: (host, port)."""

_MAX_DATAGRAM = 65535


@dataclass(slots=True)
class PeerCounters:
    """What the peer table did since start."""

    new_peers: int = 0
    """Addresses added as new peers."""
    known_peers: int = 0
    """Addresses made known (a valid MAVLink packet heard from them)."""
    expired: int = 0
    """Peers dropped because nothing was heard from them within their expiry."""
    evicted: int = 0
    """Peers pushed out of a full table by a newer one."""
    send_errors: int = 0
    """``sendto`` calls that failed (the packet was not sent to that peer)."""


class PeerTable:
    """Who the UDP server answers (sans-I/O: times are passed in, in s, any monotonic clock).

    Parameters
    ----------
    known_capacity, new_capacity
        Most known and new peers kept.
    known_expiry_s, new_expiry_s
        A peer not heard for this long (s) is dropped.
    keep_s
        A known peer heard within this time (s) is never pushed out by a newcomer.
    """

    def __init__(
        self,
        *,
        known_capacity: int = 32,
        new_capacity: int = 16,
        known_expiry_s: float = 20.0,
        new_expiry_s: float = 5.0,
        keep_s: float = 2.0,
    ) -> None:
        if known_capacity < 1 or new_capacity < 1:
            raise ValueError("a peer table holds at least one known and one other peer")
        self.known_capacity = known_capacity
        self.new_capacity = new_capacity
        self.known_expiry_s = known_expiry_s
        self.new_expiry_s = new_expiry_s
        self.keep_s = keep_s
        self.counters = PeerCounters()
        self._known: OrderedDict[Address, float] = OrderedDict()
        """Known peers -> when last heard, least recently heard first."""
        self._new: OrderedDict[Address, float] = OrderedDict()
        self._peers: list[Address] | None = None
        """The peers to send to (None: to be rebuilt after a change)."""

    def is_known(self, address: Address) -> bool:
        """Whether ``address`` is a known peer."""
        return address in self._known

    def __len__(self) -> int:
        return len(self._known) + len(self._new)

    def heard(self, address: Address, now: float, valid: bool) -> None:
        """A datagram came from ``address`` at ``now`` (``valid``: a valid MAVLink packet)."""
        known = self._known
        if address in known:
            known[address] = now
            known.move_to_end(address)
            return
        if valid and self._make_room_in_known(now):
            known[address] = now
            self._new.pop(address, None)
            self.counters.known_peers += 1
            self._peers = None
            return
        new = self._new
        if address in new:
            new[address] = now
            new.move_to_end(address)
            return
        if len(new) >= self.new_capacity:
            new.popitem(last=False)
            self.counters.evicted += 1
        new[address] = now
        self.counters.new_peers += 1
        self._peers = None

    def peers(self, now: float) -> list[Address]:
        """The peers to answer at ``now`` (the expired ones dropped first), known ones first."""
        self._expire(self._known, now - self.known_expiry_s)
        self._expire(self._new, now - self.new_expiry_s)
        if self._peers is None:
            self._peers = [*self._known, *self._new]
        return self._peers

    def _make_room_in_known(self, now: float) -> bool:
        known = self._known
        if len(known) < self.known_capacity:
            return True
        oldest, last_heard = next(iter(known.items()))
        if now - last_heard <= self.keep_s:
            return False
        del known[oldest]
        self.counters.evicted += 1
        return True

    def _expire(self, table: OrderedDict[Address, float], heard_before: float) -> None:
        while table:
            address, last_heard = next(iter(table.items()))
            if last_heard >= heard_before:
                return
            del table[address]
            self.counters.expired += 1
            self._peers = None


class UdpServer:
    """A UDP socket bound to ``host:port`` that answers the peers of a :class:`PeerTable`.

    It has what :class:`~payload_ctrl.mavlink.adapter.MavlinkTransport` uses of a pymavlink
    connection: ``fd``, ``port`` (the socket), ``recv``, ``write`` and ``close``.

    Raises
    ------
    OSError
        The address cannot be bound.
    ValueError
        ``address`` is not ``HOST:PORT``.
    """

    def __init__(self, address: str, table: PeerTable | None = None) -> None:
        host, sep, port = address.rpartition(":")
        if not sep or not port.isdigit():
            raise ValueError("UDP ports must be specified as host:port")
        self.table = table or PeerTable()
        self.port = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.port.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.port.bind((host, int(port)))
            self.port.setblocking(False)
        except BaseException:
            self.port.close()
            raise
        self.fd: int | None = self.port.fileno()

    def recv(self, _size: int = _MAX_DATAGRAM) -> bytes:
        """One datagram (its sender goes into the table), or b"" when none waits."""
        try:
            data, address = self.port.recvfrom(_MAX_DATAGRAM)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as exc:
            if exc.errno == errno.ECONNREFUSED:  # an ICMP error of an earlier send
                return b""
            raise
        table = self.table
        valid = not table.is_known(address) and sender_sysid(data) is not None
        table.heard(address, time.monotonic(), valid)
        return data

    def write(self, packet: bytes) -> None:
        """Send ``packet`` to every peer in the table (a failure is counted, not raised)."""
        sendto = self.port.sendto
        for address in self.table.peers(time.monotonic()):
            try:
                sendto(packet, address)
            except OSError:
                self.table.counters.send_errors += 1

    def close(self) -> None:
        """Close the socket."""
        self.port.close()
        self.fd = None
