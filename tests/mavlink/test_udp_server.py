"""The udpin server's peer table: bounded, expiring, known peers kept; over real sockets too."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.core.events import Requester
from payload_ctrl.mavlink.lean import claimed_sender, sender_of
from payload_ctrl.mavlink.transport import MavlinkTransport
from payload_ctrl.mavlink.udp_server import PeerTable

AUTOPILOT, GCS = ("10.0.0.1", 14550), ("10.0.0.2", 14550)
AUTOPILOT_ID, GCS_ID = (1, 1), (255, 190)
"""The (sysid, compid) their packets come from."""
NOT_VALID = None
"""``heard``'s sender for a datagram that is not a valid MAVLink packet."""


def one_shot(n: int) -> Iterator[tuple[str, int]]:
    return ((f"10.1.{i // 250}.{i % 250}", 40000 + i % 20000) for i in range(n))


def heartbeat(sysid: int = 1, *, v1: bool = False, compid: int = 1) -> bytes:
    mav = dialect.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    return bytes(mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav, force_mavlink1=v1))


def test_a_flood_of_one_shot_senders_is_bounded_and_the_known_peers_stay():
    table = PeerTable()
    table.heard(AUTOPILOT, 0.0, AUTOPILOT_ID)
    table.heard(GCS, 0.0, GCS_ID)
    for i, address in enumerate(one_shot(20_000)):
        now = i * 1e-4  # 20,000 in 2 s
        table.heard(address, now, NOT_VALID)
        if i % 100 == 0:  # the autopilot and the ground station keep talking
            table.heard(AUTOPILOT, now, AUTOPILOT_ID)
            table.heard(GCS, now, GCS_ID)
    peers = table.peers(2.0)
    assert len(peers) == 2 + table.new_capacity
    assert peers[:2] == [AUTOPILOT, GCS]
    assert table.counters.evicted == 20_000 - table.new_capacity
    assert table.peers(2.0 + table.new_expiry_s + 0.1) == [AUTOPILOT, GCS]  # the rest expire


def test_valid_one_shot_senders_cannot_push_out_active_known_peers():
    table = PeerTable(known_capacity=4, kept_capacity=2)
    table.heard(AUTOPILOT, 0.0, AUTOPILOT_ID)
    table.heard(GCS, 0.0, GCS_ID)
    for i, address in enumerate(one_shot(1000)):
        table.heard(address, 1.0 + i * 1e-4, (2 + i % 200, 190))
    peers = table.peers(1.1)
    assert AUTOPILOT in peers and GCS in peers
    assert len(peers) == 4 + table.new_capacity
    # a known peer silent for longer than keep_s gives its place to a valid newcomer: demoted to
    # the new peers, still answered
    table.heard(("10.9.9.9", 1), 3.5, (99, 1))
    assert table.is_known(("10.9.9.9", 1)) and not table.is_known(AUTOPILOT)
    assert AUTOPILOT in table.peers(3.5) and table.counters.demoted == 1


def test_a_known_peer_expires_when_silent_and_is_known_again_when_heard():
    table = PeerTable()
    table.heard(GCS, 0.0, GCS_ID)
    assert table.peers(table.known_expiry_s) == [GCS]
    assert table.peers(table.known_expiry_s + 0.01) == []
    assert table.counters.expired == 1
    table.heard(GCS, 30.0, GCS_ID)
    assert table.peers(30.0) == [GCS] and table.counters.known_peers == 2


def steady_flood(table: PeerTable, start_s: float, end_s: float) -> Iterator[float]:
    """40 valid senders (2 Hz) and 24 garbage senders (4 Hz), each on a host of its own, from
    ``start_s`` to ``end_s``, every 0.25 s; yields each round's time after it."""
    rounds = 0
    while (now := start_s + rounds * 0.25) < end_s:
        for i in range(64):
            if i >= 40:
                table.heard((f"10.3.0.{i}", 5000), now, NOT_VALID)
            elif rounds % 2 == 0:
                table.heard((f"10.2.0.{i}", 5000), now, (2 + i, 190))
        rounds += 1
        yield now


def test_a_kept_sender_is_answered_while_valid_and_garbage_senders_fill_the_table():
    table = PeerTable()
    table.heard(AUTOPILOT, 0.0, AUTOPILOT_ID)
    for now in steady_flood(table, 0.0, 3.0):
        table.heard(AUTOPILOT, now, AUTOPILOT_ID)
    assert len(table) == 48
    table.heard(GCS, 3.0, GCS_ID)  # joins: no known place is free, the new peers churn
    assert not table.is_known(GCS)
    table.keep([Requester(*GCS_ID)])  # it sent a command that runs
    assert table.is_kept(GCS) and table.is_known(GCS)
    assert table.counters.demoted == 1  # a flood sender gave its place, demoted
    for now in steady_flood(table, 3.25, 30.0):  # silent longer than a known peer's expiry
        table.heard(AUTOPILOT, now, AUTOPILOT_ID)
        assert GCS in table.peers(now) and AUTOPILOT in table.peers(now)
        assert len(table.peers(now)) <= 48
    table.heard(GCS, 30.0, GCS_ID)  # its heartbeat
    table.keep([])  # its command finished
    assert not table.is_kept(GCS) and table.is_known(GCS)  # it talks: a known peer like any
    for now in steady_flood(table, 30.0, 33.0):  # it falls silent
        table.heard(AUTOPILOT, now, AUTOPILOT_ID)
    assert not table.is_known(GCS) and table.counters.demoted == 2  # its place taken


def test_one_host_with_many_ports_cannot_fill_the_table():
    table = PeerTable()
    table.heard(AUTOPILOT, 0.0, AUTOPILOT_ID)
    for now in (0.0, 0.5, 1.0, 1.5):
        for port in range(200):  # 100 valid senders, 100 garbage, from one host
            valid = (2 + port % 100, 190) if port < 100 else NOT_VALID
            table.heard(("10.6.6.6", 6000 + port), now, valid)
        table.heard(AUTOPILOT, now, AUTOPILOT_ID)
    table.heard(GCS, 1.6, GCS_ID)
    peers = table.peers(1.6)
    assert sum(host == "10.6.6.6" for host, _port in peers) == (
        table.known_per_host + table.new_per_host
    )
    assert table.is_known(GCS) and table.is_known(AUTOPILOT)


@settings(max_examples=200, derandomize=True, deadline=None)
@given(
    st.lists(
        st.one_of(
            st.tuples(st.just("heard"), st.integers(0, 5), st.integers(0, 11), st.booleans()),
            st.tuples(st.just("keep"), st.sets(st.integers(0, 71), max_size=8)),
        ),
        max_size=300,
    )
)
def test_the_table_stays_bounded_and_kept_senders_stay_answered(steps: list[tuple[Any, ...]]):
    """Any mix of 72 addresses on 6 hosts (each address one sender, valid or not) and of senders
    to keep: at most 48 peers, 32 known, the hosts' shares (the kept ones apart), and a kept
    sender heard since it was named is answered until it is no longer named."""
    table = PeerTable()
    kept: set[int] = set()
    heard_kept: set[tuple[str, int]] = set()
    for i, step in enumerate(steps):
        now = i * 0.1
        if step[0] == "heard":
            _, host, port, valid = step
            address, number = (f"10.7.0.{host}", port), host * 12 + port
            table.heard(address, now, (1 + number, 1) if valid else NOT_VALID)
            if valid and number in kept:
                heard_kept.add(address)
        else:
            kept = set(step[1])
            table.keep([Requester(1 + n, 1) for n in sorted(kept)])
            heard_kept = set()
        peers = table.peers(now)
        assert len(peers) == len(set(peers)) == len(table) <= 48
        assert sum(table.is_known(a) for a in peers) <= table.known_capacity
        for host in {h for h, _port in peers}:
            mine = [a for a in peers if a[0] == host and not table.is_kept(a)]
            assert sum(table.is_known(a) for a in mine) <= table.known_per_host
            assert sum(not table.is_known(a) for a in mine) <= table.new_per_host
        assert heard_kept <= set(peers)
        assert all(table.is_kept(a) and table.is_known(a) for a in heard_kept)


def test_sender_of_takes_only_whole_valid_packets():
    assert sender_of(heartbeat(7, compid=3)) == (7, 3)
    assert sender_of(heartbeat(9, v1=True, compid=4)) == (9, 4)
    packet = bytearray(heartbeat(7))
    packet[-1] ^= 1
    assert sender_of(bytes(packet)) is None  # bad CRC
    assert claimed_sender(bytes(packet)) == (7, 1)  # the header's word, unchecked
    assert sender_of(heartbeat(0)) is None  # sysid 0 is nobody
    assert sender_of(heartbeat(7)[:-3]) is None  # cut
    assert sender_of(b"\xfd" + bytes(30)) is None
    assert claimed_sender(b"") is None and claimed_sender(b"\xfd\x00") is None
    unknown = bytearray(heartbeat(7))
    unknown[7:10] = (65000).to_bytes(3, "little")
    assert sender_of(bytes(unknown)) is None


@settings(max_examples=300, derandomize=True, deadline=None)
@given(st.binary(max_size=64), st.integers(1, 255), st.booleans())
def test_sender_of_agrees_with_pymavlink(noise: bytes, sysid: int, v1: bool):
    """Random bytes never pass; a valid packet passes whatever follows it, as pymavlink reads it."""
    assert sender_of(noise) is None or _pymavlink_first(noise) is not None
    data = heartbeat(sysid, v1=v1, compid=sysid // 2) + noise
    first = _pymavlink_first(data)
    assert (
        sender_of(data) == (sysid, sysid // 2) == (first.get_srcSystem(), first.get_srcComponent())
    )


def _pymavlink_first(data: bytes) -> Any:
    mav = dialect.MAVLink(None)
    mav.robust_parsing = True
    msgs = [m for m in mav.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
    return msgs[0] if msgs else None


# ---------------------------------------------------------------- over real sockets


def receive(sock: socket.socket, timeout_s: float = 0.3) -> bytes:
    sock.settimeout(timeout_s)
    try:
        return sock.recv(65535)
    except (TimeoutError, BlockingIOError):
        return b""


@pytest.fixture
def server() -> Iterator[MavlinkTransport]:
    transport = MavlinkTransport("udpin:127.0.0.1:0")
    yield transport
    transport.close()


def drain(server: MavlinkTransport) -> int:
    n = 0
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        if server.recv():
            n += 1
        else:
            time.sleep(0.001)
            if not server.recv():
                return n
            n += 1
    return n


def test_a_one_shot_sender_is_not_answered_once_newer_senders_came(server: MavlinkTransport):
    address = ("127.0.0.1", server.local_port())
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    early = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    floods = []
    try:
        gcs.sendto(heartbeat(255), address)
        early.sendto(b"\x00 not MAVLink", address)
        for _ in range(64):  # one-shot senders, each from its own socket (64 fit any socket buffer)
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.sendto(b"\x00 flood", address)
            floods.append(s)
        assert drain(server) == 66
        table = server.peer_table
        assert table is not None and len(table) == 1 + table.new_per_host  # all from one host
        server.send(heartbeat(1))
        assert receive(gcs) == heartbeat(1)  # the ground station is answered
        assert receive(early, 0.1) == b""  # the early one-shot sender is not any more
        answered = sum(bool(receive(s, 0.0 if i else 0.1)) for i, s in enumerate(floods))
        assert answered <= table.new_per_host
    finally:
        for s in (gcs, early, *floods):
            s.close()


def test_a_kept_sender_is_answered_over_real_sockets_whatever_joins_after_it(
    server: MavlinkTransport,
):
    """40 valid senders and 24 garbage senders, each on a loopback host of its own, fill the
    table; a ground station joins (a new peer), is kept for its (sysid, compid) as the server
    read them off its packet, and is answered while 24 more garbage senders come."""
    address = ("127.0.0.1", server.local_port())
    table = server.peer_table
    assert table is not None
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    senders = []
    try:

        def flood(kind: int, n: int, data: bytes | None) -> None:
            for i in range(n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                s.bind((f"127.0.{kind}.{1 + i}", 0))
                s.sendto(data or heartbeat(2 + i, compid=190), address)
                senders.append(s)
            assert drain(server) == n

        flood(2, 40, None)
        flood(3, 24, b"\x00 garbage")
        gcs.sendto(heartbeat(255, compid=190), address)
        assert drain(server) == 1
        table.keep([Requester(255, 190)])
        assert table.is_kept(gcs.getsockname()) and table.is_known(gcs.getsockname())
        flood(4, 24, b"\x00 more garbage")
        server.send(heartbeat(1))
        assert receive(gcs) == heartbeat(1)
        assert len(table) == 48
    finally:
        for s in (gcs, *senders):
            s.close()
