"""A seeded fuzz of the FTP server: mutated requests from several clients, properties checked.

Shared by the suite's short run (tests/mavlink/test_ftp.py) and the full one
(bench/fuzz_ftp.py). Each input is a valid request of every opcode (and of none) changed by
the project's seeded mutator (tests/fuzzing/mutator.py), sent by one of a few clients at a
time that moves on; an escape is any exception, a violation any reply that breaks the rules
below, checked on every reply.
"""

from __future__ import annotations

import struct
import tracemalloc
from dataclasses import dataclass, field

from payload_ctrl.core.events import Requester
from payload_ctrl.mavlink.ftp import (
    HEADER,
    MAX_BURST_PACKETS,
    MAX_CLIENTS,
    MAX_SESSIONS,
    PAYLOAD_LEN,
    FtpServer,
    Opcode,
    VirtualTree,
)
from tests.fuzzing.mutator import Mutator

FILES = {
    "metadata/general.json": b'{"version": 1}',
    "metadata/parameters.json": bytes(range(256)) * 40,
    "metadata/empty.json": b"",
    "a/b/c/deep.bin": b"x" * 239 * 2,
}
PATHS = [b"/metadata/parameters.json\0", b"metadata/general.json", b"/", b"a/b", b"../etc"]
CLIENTS = [Requester(255, 190), Requester(1, 195), Requester(42, 42)]


def request(seq: int, session: int, opcode: int, size: int, offset: int, data: bytes) -> bytes:
    """A request payload (251 bytes)."""
    return (HEADER.pack(seq, session, opcode, size, 0, 0, 0, offset) + data).ljust(
        PAYLOAD_LEN, b"\0"
    )[:PAYLOAD_LEN]


def seeds() -> list[bytes]:
    """Valid requests of every opcode, each path and a few offsets."""
    out = []
    for opcode in [*Opcode, 16, 200]:
        for path in PATHS:
            for offset in (0, 239, 10_000):
                out.append(request(7, 0, opcode, len(path), offset, path))
        out.append(request(9, 1, opcode, 239, 239, b""))
    for session in range(6):  # more opens than places
        path = PATHS[session % 2]
        out.append(request(session, session, Opcode.OPEN_FILE_RO, len(path), 0, path))
    return out


@dataclass
class FuzzTally:
    """What a run saw."""

    inputs: int = 0
    replies: int = 0
    escapes: int = 0
    violations: int = 0
    acks: int = 0
    naks: int = 0
    peak_bytes: int = 0
    max_sessions_seen: int = 0
    first_failures: list[str] = field(default_factory=list)


def _check(req: bytes, replies: list[bytes], server: FtpServer) -> str:
    """Why ``replies`` break a rule ("" when they do not)."""
    if not 1 <= len(replies) <= MAX_BURST_PACKETS:
        return f"{len(replies)} replies"
    raw = req[:PAYLOAD_LEN].ljust(PAYLOAD_LEN, b"\0")
    seq, session, opcode = struct.unpack_from("<HBB", raw)
    for reply in replies:
        if len(reply) != PAYLOAD_LEN:
            return f"reply of {len(reply)} bytes"
        _seq, r_session, r_op, r_size, r_req = struct.unpack_from("<HBBBB", reply)
        if r_op not in (Opcode.ACK, Opcode.NAK) or r_req != opcode or r_session != session:
            return f"reply op {r_op} req {r_req} session {r_session} to op {opcode}"
        if r_size > PAYLOAD_LEN - HEADER.size or (r_op == Opcode.NAK and r_size not in (1, 2)):
            return f"reply size {r_size}"
    if struct.unpack_from("<H", replies[0])[0] != (seq + 1) % 0x10000:
        return "first reply's seq is not the request's + 1"
    if server.counters.sessions_open > MAX_SESSIONS:
        return f"{server.counters.sessions_open} sessions"
    return ""


def fuzz(inputs: int, seed: int, *, measure_memory: bool = False) -> FuzzTally:
    """Run ``inputs`` mutated requests against a fresh server; the tally of what happened."""
    tally = FuzzTally()
    server = FtpServer(VirtualTree(FILES))
    mutator = Mutator(seeds(), seed, max_len=PAYLOAD_LEN + 20)
    rng = mutator.rng
    now = 0.0
    if measure_memory:
        tracemalloc.start()
    try:
        for _ in range(inputs):
            data = mutator.next()
            client = rng.choice(CLIENTS)
            now += rng.choice((0.0, 0.001, 0.5, 3.0))
            tally.inputs += 1
            try:
                replies = server.handle(now, client, data)
            except Exception as exc:  # an escape: counted, the run goes on
                tally.escapes += 1
                if len(tally.first_failures) < 5:
                    tally.first_failures.append(f"{type(exc).__name__}: {exc} for {data.hex()}")
                continue
            tally.replies += len(replies)
            for reply in replies:
                tally.acks += reply[3] == Opcode.ACK
                tally.naks += reply[3] == Opcode.NAK
            why = _check(data, replies, server)
            if why:
                tally.violations += 1
                if len(tally.first_failures) < 5:
                    tally.first_failures.append(f"{why} for {data.hex()}")
            tally.max_sessions_seen = max(tally.max_sessions_seen, server.counters.sessions_open)
        if measure_memory:
            tally.peak_bytes = tracemalloc.get_traced_memory()[1]
    finally:
        if measure_memory:
            tracemalloc.stop()
    assert len(CLIENTS) <= MAX_CLIENTS
    return tally
