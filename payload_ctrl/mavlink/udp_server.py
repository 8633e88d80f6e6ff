"""The ``udpin`` server: one UDP socket, and a bounded table of the peers it answers.

pymavlink's ``udpin`` keeps every address it ever heard and sends each packet to all of them, so
20,000 one-shot senders cost 20,000 ``sendto`` per packet for good. Here a peer is kept only
while it keeps talking, and the table is bounded (:class:`PeerTable`):

- A **known** peer sent a whole MAVLink packet of a message the dialect knows, with a correct
  CRC and a sysid of 1-255 (the autopilot, a ground station, a router). Up to ``known_capacity``
  (32) are kept, at most ``known_per_host`` (8) of one host (IP); each expires
  ``known_expiry_s`` (20 s) after it was last heard. A newcomer never pushes out a known peer
  heard within ``keep_s`` (2 s): the autopilot and the ground station, which send every second
  or faster, keep their places under any flood. A known peer that gives its place is demoted to
  the new peers, not dropped.
- Any other sender (garbage, an unknown message, a bad CRC) is **new**: up to ``new_capacity``
  (16), at most ``new_per_host`` (4) of one host, least recently heard pushed out first (of its
  own host when that host has its share), each expiring after ``new_expiry_s`` (5 s). A valid
  sender that finds no place among the known peers waits here too.
- The senders the component owes answers (the controller, the senders of running commands and
  of parameter downloads) are **kept**: :meth:`PeerTable.keep` names them by (sysid, compid),
  and the addresses they were heard from, up to ``kept_capacity`` (8), are known peers that are
  neither pushed out nor expired while kept. A kept address that finds the known peers full takes
  the place of the least recently heard one (demoted).

Packets go to every peer in the table (at most 48 ``sendto``), known ones first. What the table
did is counted in :class:`PeerCounters`.
"""

from __future__ import annotations

import errno
import socket
import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

from payload_ctrl.core.events import Requester
from payload_ctrl.mavlink.lean import Sender, claimed_sender, sender_of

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
    """Peers pushed out of a full table (or of their host's share) by a newer one."""
    demoted: int = 0
    """Known peers that gave their place to another and became new peers."""
    kept: int = 0
    """Addresses kept because the component owed their sender answers."""
    kept_full: int = 0
    """Datagrams of such a sender whose address could not be kept (``kept_capacity`` were)."""
    send_errors: int = 0
    """``sendto`` calls that failed (the packet was not sent to that peer)."""


@dataclass(slots=True)
class _Peer:
    heard_s: float
    """When it was last heard (s); for a demoted peer, when it was demoted."""
    sender: Sender | None
    """The (sysid, compid) of the latest valid packet heard from it (None: none yet)."""


class _Tier:
    """Peers by address, least recently heard first, with a count per host."""

    __slots__ = ("hosts", "peers")

    def __init__(self) -> None:
        self.peers: OrderedDict[Address, _Peer] = OrderedDict()
        self.hosts: dict[str, int] = {}

    def add(self, address: Address, peer: _Peer) -> None:
        self.peers[address] = peer
        self.hosts[address[0]] = self.hosts.get(address[0], 0) + 1

    def remove(self, address: Address) -> _Peer:
        peer = self.peers.pop(address)
        host = address[0]
        left = self.hosts[host] - 1
        if left:
            self.hosts[host] = left
        else:
            del self.hosts[host]
        return peer

    def least_recent(self, skip: dict[Address, Sender], host: str | None = None) -> Address | None:
        """The least recently heard address not in ``skip`` (of ``host``, if given)."""
        for address in self.peers:
            if address not in skip and (host is None or address[0] == host):
                return address
        return None


class PeerTable:
    """Who the UDP server answers (sans-I/O: times are passed in, in s, any monotonic clock).

    Parameters
    ----------
    known_capacity, new_capacity
        Most known and new peers kept.
    known_per_host, new_per_host
        Most known and new peers of one host (IP).
    known_expiry_s, new_expiry_s
        A peer not heard for this long (s) is dropped.
    keep_s
        A known peer heard within this time (s) is never pushed out by a newcomer.
    kept_capacity
        Most addresses kept for the senders :meth:`keep` names (within ``known_capacity``).

    Raises
    ------
    ValueError
        A capacity or share below 1, or ``kept_capacity`` above ``known_capacity``.
    """

    def __init__(
        self,
        *,
        known_capacity: int = 32,
        new_capacity: int = 16,
        known_per_host: int = 8,
        new_per_host: int = 4,
        known_expiry_s: float = 20.0,
        new_expiry_s: float = 5.0,
        keep_s: float = 2.0,
        kept_capacity: int = 8,
    ) -> None:
        if min(known_capacity, new_capacity, known_per_host, new_per_host, kept_capacity) < 1:
            raise ValueError("peer table capacities and per-host shares must be at least 1")
        if kept_capacity > known_capacity:
            raise ValueError("kept_capacity must not exceed known_capacity")
        self.known_capacity = known_capacity
        self.new_capacity = new_capacity
        self.known_per_host = known_per_host
        self.new_per_host = new_per_host
        self.known_expiry_s = known_expiry_s
        self.new_expiry_s = new_expiry_s
        self.keep_s = keep_s
        self.kept_capacity = kept_capacity
        self.counters = PeerCounters()
        self._known = _Tier()
        self._new = _Tier()
        self._asked: tuple[Requester, ...] = ()
        """The senders :meth:`keep` was last given, as given."""
        self._kept_senders: frozenset[Sender] = frozenset()
        self._kept: dict[Address, Sender] = {}
        """Kept addresses (all of them known peers) -> the sender they are kept for."""
        self._peers: list[Address] | None = None
        """The peers to send to (None: to be rebuilt after a change)."""
        self._now = 0.0
        """The latest time the table was given (s)."""

    def is_known(self, address: Address) -> bool:
        """Whether ``address`` is a known peer."""
        return address in self._known.peers

    def is_kept(self, address: Address) -> bool:
        """Whether ``address`` is kept for a sender :meth:`keep` named."""
        return address in self._kept

    def __len__(self) -> int:
        return len(self._known.peers) + len(self._new.peers)

    def heard(self, address: Address, now: float, sender: Sender | None) -> None:
        """A datagram came from ``address`` at ``now``; ``sender``: the (sysid, compid) of the
        valid MAVLink packet it starts with, None if it is not one (of a known peer, what its
        header says: :class:`UdpServer` does not check a known peer's CRC)."""
        self._now = now
        known = self._known.peers
        peer = known.get(address)
        if peer is not None:
            peer.heard_s = now
            known.move_to_end(address)
            if sender is not None:
                peer.sender = sender
                if sender in self._kept_senders and address not in self._kept:
                    self._keep_address(address, sender, now)
            return
        fresh = address not in self._new.peers
        if fresh:
            peer = _Peer(now, sender)
        else:
            peer = self._new.remove(address)
            peer.heard_s = now
            if sender is not None:
                peer.sender = sender
        if sender is not None:
            if sender in self._kept_senders and self._keep_address(address, sender, now, peer):
                return
            if self._make_known(address, peer, now, forced=False):
                return
        self._make_new(address, peer)
        if fresh:
            self.counters.new_peers += 1

    def keep(self, senders: Sequence[Requester]) -> None:
        """Keep answering ``senders`` (most important first), whatever else is heard, until
        they are no longer named: the addresses they are heard from become kept known peers (up
        to ``kept_capacity``); those of senders no longer named are not kept."""
        if senders == self._asked:
            return
        self._asked = tuple(senders)
        wanted = [(s.sysid, s.compid) for s in senders]
        self._kept_senders = frozenset(wanted)
        self._kept = {a: s for a, s in self._kept.items() if s in self._kept_senders}
        for sender in wanted:
            heard = [*self._known.peers.items(), *self._new.peers.items()]
            for address, peer in heard:
                if peer.sender == sender and address not in self._kept:
                    known = address in self._known.peers
                    self._keep_address(address, sender, self._now, None if known else peer)

    def peers(self, now: float) -> list[Address]:
        """The peers to answer at ``now`` (the expired ones dropped first), known ones first."""
        self._now = now
        self._expire(self._known, now - self.known_expiry_s)
        self._expire(self._new, now - self.new_expiry_s)
        if self._peers is None:
            self._peers = [*self._known.peers, *self._new.peers]
        return self._peers

    def _keep_address(
        self, address: Address, sender: Sender, now: float, other: _Peer | None = None
    ) -> bool:
        """Keep ``address`` for ``sender``; ``other``: its entry when it is not a known peer
        (it is made one). False when ``kept_capacity`` addresses are kept already."""
        if len(self._kept) >= self.kept_capacity:
            self.counters.kept_full += 1
            return False
        if other is not None:
            if address in self._new.peers:
                self._new.remove(address)
            # forced, it finds a place: fewer than kept_capacity <= known_capacity are kept
            self._make_known(address, other, now, forced=True)
        self._kept[address] = sender
        self.counters.kept += 1
        return True

    def _make_known(self, address: Address, peer: _Peer, now: float, *, forced: bool) -> bool:
        """Add ``peer`` to the known peers, in the place of the least recently heard one (of its
        host, if that host has its share) if need be, which is demoted. Unless ``forced``, a
        peer heard within ``keep_s`` keeps its place (then False)."""
        known = self._known
        host = address[0]
        victim: Address | None = None
        if not forced and known.hosts.get(host, 0) >= self.known_per_host:
            victim = known.least_recent(self._kept, host)
            if victim is None:
                return False
        elif len(known.peers) >= self.known_capacity:
            victim = known.least_recent(self._kept)
            if victim is None:
                return False
        if victim is not None:
            if not forced and now - known.peers[victim].heard_s <= self.keep_s:
                return False
            demoted = known.remove(victim)
            demoted.heard_s = now
            self.counters.demoted += 1
            self._make_new(victim, demoted)
        known.add(address, peer)
        self.counters.known_peers += 1
        self._peers = None
        return True

    def _make_new(self, address: Address, peer: _Peer) -> None:
        """Add ``peer`` to the new peers, pushing out the least recently heard one (of its host,
        if that host has its share) when full."""
        new = self._new
        victim: Address | None = None
        if new.hosts.get(address[0], 0) >= self.new_per_host:
            victim = new.least_recent(self._kept, address[0])
        elif len(new.peers) >= self.new_capacity:
            victim = next(iter(new.peers))
        if victim is not None:
            new.remove(victim)
            self.counters.evicted += 1
        new.add(address, peer)
        self._peers = None

    def _expire(self, tier: _Tier, heard_before: float) -> None:
        stale = []
        for address, peer in tier.peers.items():
            if peer.heard_s >= heard_before:
                break
            if address not in self._kept:
                stale.append(address)
        for address in stale:
            tier.remove(address)
            self.counters.expired += 1
            self._peers = None


class UdpServer:
    """A UDP socket bound to ``host:port`` that answers the peers of a :class:`PeerTable`.

    It has what :class:`~payload_ctrl.mavlink.transport.MavlinkTransport` uses of a pymavlink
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
        # a known peer is taken at its header's word (the codec checks its packets)
        sender = claimed_sender(data) if table.is_known(address) else sender_of(data)
        table.heard(address, time.monotonic(), sender)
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
