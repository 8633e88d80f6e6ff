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
from payload_ctrl.mavlink.adapter import MavlinkTransport
from payload_ctrl.mavlink.lean import sender_sysid
from payload_ctrl.mavlink.udp_server import PeerTable

AUTOPILOT, GCS = ("10.0.0.1", 14550), ("10.0.0.2", 14550)


def one_shot(n: int) -> Iterator[tuple[str, int]]:
    return ((f"10.1.{i // 250}.{i % 250}", 40000 + i % 20000) for i in range(n))


def heartbeat(sysid: int = 1, *, v1: bool = False) -> bytes:
    mav = dialect.MAVLink(None, srcSystem=sysid, srcComponent=1)
    return bytes(mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav, force_mavlink1=v1))


def test_a_flood_of_one_shot_senders_is_bounded_and_the_known_peers_stay():
    table = PeerTable()
    table.heard(AUTOPILOT, 0.0, valid=True)
    table.heard(GCS, 0.0, valid=True)
    for i, address in enumerate(one_shot(20_000)):
        now = i * 1e-4  # 20,000 in 2 s
        table.heard(address, now, valid=False)
        if i % 100 == 0:  # the autopilot and the ground station keep talking
            table.heard(AUTOPILOT, now, valid=True)
            table.heard(GCS, now, valid=True)
    peers = table.peers(2.0)
    assert len(peers) == 2 + table.new_capacity
    assert peers[:2] == [AUTOPILOT, GCS]
    assert table.counters.evicted == 20_000 - table.new_capacity
    assert table.peers(2.0 + table.new_expiry_s + 0.1) == [AUTOPILOT, GCS]  # the rest expire


def test_valid_one_shot_senders_cannot_push_out_active_known_peers():
    table = PeerTable(known_capacity=4)
    table.heard(AUTOPILOT, 0.0, valid=True)
    table.heard(GCS, 0.0, valid=True)
    for i, address in enumerate(one_shot(1000)):
        table.heard(address, 1.0 + i * 1e-4, valid=True)
    peers = table.peers(1.1)
    assert AUTOPILOT in peers and GCS in peers
    assert len(peers) == 4 + table.new_capacity
    # a known peer silent for longer than keep_s gives its place to a valid newcomer
    table.heard(("10.9.9.9", 1), 3.5, valid=True)
    assert AUTOPILOT not in table.peers(3.5) and table.is_known(("10.9.9.9", 1))


def test_a_known_peer_expires_when_silent_and_is_known_again_when_heard():
    table = PeerTable()
    table.heard(GCS, 0.0, valid=True)
    assert table.peers(table.known_expiry_s) == [GCS]
    assert table.peers(table.known_expiry_s + 0.01) == []
    assert table.counters.expired == 1
    table.heard(GCS, 30.0, valid=True)
    assert table.peers(30.0) == [GCS] and table.counters.known_peers == 2


def test_sender_sysid_takes_only_whole_valid_packets():
    assert sender_sysid(heartbeat(7)) == 7
    assert sender_sysid(heartbeat(9, v1=True)) == 9
    packet = bytearray(heartbeat(7))
    packet[-1] ^= 1
    assert sender_sysid(bytes(packet)) is None  # bad CRC
    assert sender_sysid(heartbeat(0)) is None  # sysid 0 is nobody
    assert sender_sysid(heartbeat(7)[:-3]) is None  # cut
    assert sender_sysid(b"\xfd" + bytes(30)) is None
    unknown = bytearray(heartbeat(7))
    unknown[7:10] = (65000).to_bytes(3, "little")
    assert sender_sysid(bytes(unknown)) is None


@settings(max_examples=300, derandomize=True, deadline=None)
@given(st.binary(max_size=64), st.integers(1, 255), st.booleans())
def test_sender_sysid_agrees_with_pymavlink(noise: bytes, sysid: int, v1: bool):
    """Random bytes never pass; a valid packet passes whatever follows it, as pymavlink reads it."""
    assert sender_sysid(noise) is None or _pymavlink_first(noise) is not None
    data = heartbeat(sysid, v1=v1) + noise
    assert sender_sysid(data) == sysid == _pymavlink_first(data).get_srcSystem()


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
        assert table is not None and len(table) == 1 + table.new_capacity
        server.send(heartbeat(1))
        assert receive(gcs) == heartbeat(1)  # the ground station is answered
        assert receive(early, 0.1) == b""  # the early one-shot sender is not any more
        assert sum(bool(receive(s, 0.0 if i else 0.1)) for i, s in enumerate(floods)) <= 16
    finally:
        for s in (gcs, early, *floods):
            s.close()
