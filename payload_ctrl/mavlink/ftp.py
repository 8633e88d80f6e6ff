"""A read-only MAVLink FTP server over a fixed virtual tree, sans-I/O.

The protocol of mavlink.io "File Transfer Protocol (FTP)": each FILE_TRANSFER_PROTOCOL payload
(251 bytes) is a 12-byte header (``seq_number`` u16, ``session``, ``opcode``, ``size``,
``req_opcode``, ``burst_complete``, padding u8, ``offset`` u32, little-endian) and up to 239
bytes of data. :meth:`FtpServer.handle` takes one request payload and returns the reply
payloads: one ACK or NAK, or the packets of a burst. Nothing here raises on what a client sends:
every request gets an answer (NAK with the error of the spec), and the server's memory is
bounded (:data:`MAX_SESSIONS` sessions, :data:`MAX_CLIENTS` remembered replies).

What clients need, read from their sources (MAVSDK 4.1 ``mavlink_ftp_client.cpp``, MAVProxy
1.8.75 ``mavproxy_ftp.py``):

- the session is the one the client names (both send their own session byte and never take one
  from the open's ACK, as ArduPilot's server does); sessions are kept per client, so two
  clients naming session 0 do not collide;
- a reply's ``seq_number`` is the request's + 1 (MAVProxy matches replies that way), and a
  repeated request (the same bytes, after a lost reply) gets the same reply again, not a second
  run of it (a lost TerminateSession ACK, asked again, is still an ACK);
- burst packets count up from the request's + 1 but skip + 2: MAVSDK ignores a reply whose
  ``seq_number`` equals the last one it received, and its next request is the burst request's
  + 1, answered with + 2;
- paths may come with a terminating NUL (MAVSDK sends ``size = len + 1``) and with or without a
  leading ``/``.

CRC32 (CalcFileCRC32) is the one ArduPilot, PX4 and MAVSDK compute: the reflected CRC-32 table
from a zero seed and no final inversion (:func:`ftp_crc32`).
"""

from __future__ import annotations

import struct
import zlib
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum

from payload_ctrl.core.events import Requester

MAV_PROTOCOL_CAPABILITY_FTP = 32
"""AUTOPILOT_VERSION's bit that says a component serves MAVLink FTP (mavlink.io "FTP":
Protocol Discovery)."""
PAYLOAD_LEN = 251
"""FILE_TRANSFER_PROTOCOL ``payload`` is uint8_t[251]."""
HEADER = struct.Struct("<HBBBBBBI")
"""seq_number, session, opcode, size, req_opcode, burst_complete, padding, offset."""
DATA_MAX = PAYLOAD_LEN - HEADER.size
"""239 data bytes after the header."""
MAX_SESSIONS = 4
"""Open files at once, over all clients."""
SESSION_IDLE_S = 10.0
"""A session unused this long (s) gives its place to a new open when all are taken."""
MAX_CLIENTS = 8
"""Clients whose last reply is kept for a repeated request (least recently heard forgotten)."""
MAX_BURST_PACKETS = 32
"""Packets of one burst (32 x 239 = 7.6 kB); the client asks for the next burst."""


class Opcode(IntEnum):
    """FTP opcodes (mavlink.io "FTP": Opcodes)."""

    NONE = 0
    TERMINATE_SESSION = 1
    RESET_SESSIONS = 2
    LIST_DIRECTORY = 3
    OPEN_FILE_RO = 4
    READ_FILE = 5
    CREATE_FILE = 6
    WRITE_FILE = 7
    REMOVE_FILE = 8
    CREATE_DIRECTORY = 9
    REMOVE_DIRECTORY = 10
    OPEN_FILE_WO = 11
    TRUNCATE_FILE = 12
    RENAME = 13
    CALC_FILE_CRC32 = 14
    BURST_READ_FILE = 15
    ACK = 128
    NAK = 129


class FtpError(IntEnum):
    """NAK error codes (mavlink.io "FTP": NAK Error Information), the NAK's first data byte."""

    NONE = 0
    FAIL = 1
    FAIL_ERRNO = 2
    INVALID_DATA_SIZE = 3
    INVALID_SESSION = 4
    NO_SESSIONS_AVAILABLE = 5
    EOF = 6
    UNKNOWN_COMMAND = 7
    FILE_EXISTS = 8
    FILE_PROTECTED = 9
    FILE_NOT_FOUND = 10


WRITE_OPS = frozenset(
    {
        Opcode.CREATE_FILE,
        Opcode.WRITE_FILE,
        Opcode.REMOVE_FILE,
        Opcode.CREATE_DIRECTORY,
        Opcode.REMOVE_DIRECTORY,
        Opcode.OPEN_FILE_WO,
        Opcode.TRUNCATE_FILE,
        Opcode.RENAME,
    }
)
"""Operations that would change the tree: NAK FILE_PROTECTED (the tree is read-only)."""


def ftp_crc32(data: bytes) -> int:
    """CRC32 as the FTP servers compute it: reflected table (0xEDB88320), seed 0, no final xor.

    zlib's CRC-32 starts from and ends with an inversion; seeding it with 0xFFFFFFFF and
    inverting its result cancels both.
    """
    return zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF


@dataclass(frozen=True, slots=True)
class FtpRequest:
    """One request payload, parsed (``data`` cut to ``size``, at most 239 bytes)."""

    seq: int
    session: int
    opcode: int
    size: int
    offset: int
    data: bytes

    @classmethod
    def parse(cls, payload: bytes) -> FtpRequest:
        """The request in ``payload`` (short payloads are read as zero-filled, as MAVLink 2
        trims trailing zeros)."""
        raw = bytes(payload[:PAYLOAD_LEN]).ljust(PAYLOAD_LEN, b"\0")
        seq, session, opcode, size, _req, _burst, _pad, offset = HEADER.unpack_from(raw)
        return cls(seq, session, opcode, size, offset, raw[HEADER.size : HEADER.size + size])


def _reply(
    request: FtpRequest,
    opcode: Opcode,
    data: bytes = b"",
    *,
    seq: int | None = None,
    offset: int | None = None,
    burst_complete: bool = False,
) -> bytes:
    header = HEADER.pack(
        (request.seq + 1) % 0x10000 if seq is None else seq,
        request.session,
        opcode,
        len(data),
        request.opcode & 0xFF,
        int(burst_complete),
        0,
        request.offset if offset is None else offset,
    )
    return (header + data).ljust(PAYLOAD_LEN, b"\0")


def _nak(request: FtpRequest, error: FtpError) -> bytes:
    return _reply(request, Opcode.NAK, bytes([error]))


class VirtualTree:
    """A fixed tree of read-only files, by path (``"dir/name"``, no leading ``/``).

    Directories are the paths' parents; the root is ``""``. Two trees of the same files are
    equal.
    """

    def __init__(self, files: Mapping[str, bytes]) -> None:
        self._files: dict[str, bytes] = {}
        for raw, data in files.items():
            path = self.normalise(raw)
            if not path:
                raise ValueError(f"not a plain file path: {raw!r}")
            self._files[path] = bytes(data)
        dirs: dict[str, set[str]] = {"": set()}
        for path in self._files:
            parts = path.split("/")
            for depth in range(len(parts)):
                parent = "/".join(parts[:depth])
                dirs.setdefault(parent, set()).add("/".join(parts[: depth + 1]))
        self._dirs = {d: sorted(children) for d, children in dirs.items()}

    def __eq__(self, other: object) -> bool:
        return isinstance(other, VirtualTree) and self._files == other._files

    def __hash__(self) -> int:
        return hash(tuple(sorted(self._files.items())))

    @staticmethod
    def normalise(raw: bytes | str) -> str | None:
        """``raw`` as a tree path, or None if it is not one (not ASCII, ``..``, empty parts)."""
        if isinstance(raw, bytes):
            raw = raw.split(b"\0", 1)[0]
            if not raw.isascii():
                return None
            raw = raw.decode("ascii")
        parts = [p for p in raw.strip("/").split("/") if p not in ("", ".")]
        if any(p == ".." or not p.isprintable() for p in parts):
            return None
        return "/".join(parts)

    def file(self, path: str) -> bytes | None:
        """The file at ``path``, or None."""
        return self._files.get(path)

    def entries(self, path: str) -> list[bytes] | None:
        """The listing entries of directory ``path`` (``F<name>\\t<size>``, ``D<name>``), or
        None if it is not a directory."""
        children = self._dirs.get(path)
        if children is None:
            return None
        out = []
        for child in children:
            name = child.rsplit("/", 1)[-1].encode("ascii")
            data = self._files.get(child)
            out.append(b"D" + name if data is None else b"F" + name + b"\t%d" % len(data))
        return out

    @property
    def files(self) -> Mapping[str, bytes]:
        """Every file by path."""
        return self._files


@dataclass(slots=True)
class _Session:
    data: bytes
    last_used_s: float


@dataclass(frozen=True, slots=True)
class FtpCounters:
    """What the server answered (a snapshot)."""

    requests: int
    naks: int
    sessions_open: int


class FtpServer:
    """The arm's MAVLink FTP server: read-only, bounded, every request answered.

    Parameters
    ----------
    tree
        The files served.
    max_sessions
        Open files at once, over all clients.
    session_idle_s
        How long (s) an unused session keeps its place against a new open when all are taken.
    """

    def __init__(
        self,
        tree: VirtualTree,
        max_sessions: int = MAX_SESSIONS,
        session_idle_s: float = SESSION_IDLE_S,
    ) -> None:
        self.tree = tree
        self._max_sessions = max_sessions
        self._idle_s = session_idle_s
        self._sessions: dict[tuple[Requester, int], _Session] = {}
        self._last: OrderedDict[Requester, tuple[bytes, list[bytes]]] = OrderedDict()
        self._requests = 0
        self._naks = 0

    @property
    def counters(self) -> FtpCounters:
        """Requests handled, NAKs sent, sessions open now."""
        return FtpCounters(self._requests, self._naks, len(self._sessions))

    def handle(self, now: float, client: Requester, payload: bytes) -> list[bytes]:
        """The reply payloads (251 bytes each) to ``client``'s request ``payload`` at ``now``
        (s): one ACK or NAK, or a burst's packets."""
        self._requests += 1
        key = bytes(payload[:PAYLOAD_LEN]).rstrip(b"\0")
        last = self._last.get(client)
        if last is not None and last[0] == key:
            self._last.move_to_end(client)
            return list(last[1])
        request = FtpRequest.parse(payload)
        replies = self._answer(now, client, request)
        self._naks += sum(1 for r in replies if r[3] == Opcode.NAK)
        if request.opcode != Opcode.BURST_READ_FILE:  # a burst is cheap to read again
            self._last[client] = (key, replies)
            self._last.move_to_end(client)
            while len(self._last) > MAX_CLIENTS:
                self._last.popitem(last=False)
        return replies

    # ------------------------------------------------------------ operations

    def _answer(self, now: float, client: Requester, request: FtpRequest) -> list[bytes]:
        op = request.opcode
        if op in WRITE_OPS:
            return [_nak(request, FtpError.FILE_PROTECTED)]
        if op == Opcode.LIST_DIRECTORY:
            return [self._list(request)]
        if op == Opcode.OPEN_FILE_RO:
            return [self._open(now, client, request)]
        if op == Opcode.CALC_FILE_CRC32:
            return [self._crc(request)]
        if op == Opcode.TERMINATE_SESSION:
            if self._sessions.pop((client, request.session), None) is None:
                return [_nak(request, FtpError.INVALID_SESSION)]
            return [_reply(request, Opcode.ACK)]
        if op == Opcode.RESET_SESSIONS:  # the sender's own: one client cannot end another's
            for mine in [k for k in self._sessions if k[0] == client]:
                del self._sessions[mine]
            return [_reply(request, Opcode.ACK)]
        if op in (Opcode.READ_FILE, Opcode.BURST_READ_FILE):
            session = self._sessions.get((client, request.session))
            if session is None:
                return [_nak(request, FtpError.INVALID_SESSION)]
            session.last_used_s = now
            if request.offset >= len(session.data):
                return [_nak(request, FtpError.EOF)]
            if op == Opcode.READ_FILE:
                return [self._read(request, session.data)]
            return self._burst(request, session.data)
        return [_nak(request, FtpError.UNKNOWN_COMMAND)]

    def _path(self, request: FtpRequest) -> str | None:
        return self.tree.normalise(request.data)

    def _list(self, request: FtpRequest) -> bytes:
        path = self._path(request)
        entries = self.tree.entries(path) if path is not None else None
        if entries is None:
            return _nak(request, FtpError.FILE_NOT_FOUND)
        if request.offset >= len(entries):
            return _nak(request, FtpError.EOF)
        data = b""
        for entry in entries[request.offset :]:
            if len(data) + len(entry) + 1 > DATA_MAX:
                break
            data += entry + b"\0"
        return _reply(request, Opcode.ACK, data)

    def _open(self, now: float, client: Requester, request: FtpRequest) -> bytes:
        path = self._path(request)
        data = self.tree.file(path) if path is not None else None
        if data is None:
            return _nak(request, FtpError.FILE_NOT_FOUND)
        key = (client, request.session)
        if key not in self._sessions and len(self._sessions) >= self._max_sessions:
            idle = min(self._sessions, key=lambda k: self._sessions[k].last_used_s)
            if now - self._sessions[idle].last_used_s < self._idle_s:
                return _nak(request, FtpError.NO_SESSIONS_AVAILABLE)
            del self._sessions[idle]
        self._sessions[key] = _Session(data, now)  # the same session opened again: this file
        return _reply(request, Opcode.ACK, struct.pack("<I", len(data)))

    def _crc(self, request: FtpRequest) -> bytes:
        path = self._path(request)
        data = self.tree.file(path) if path is not None else None
        if data is None:
            return _nak(request, FtpError.FILE_NOT_FOUND)
        return _reply(request, Opcode.ACK, struct.pack("<I", ftp_crc32(data)))

    @staticmethod
    def _read(request: FtpRequest, data: bytes) -> bytes:
        if request.size == 0:
            return _nak(request, FtpError.INVALID_DATA_SIZE)
        start = request.offset
        return _reply(request, Opcode.ACK, data[start : start + min(request.size, DATA_MAX)])

    @staticmethod
    def _burst(request: FtpRequest, data: bytes) -> list[bytes]:
        """Packets from ``offset`` of ``size`` bytes each (239 if 0 or more), to the end of the
        file or :data:`MAX_BURST_PACKETS`; the last says ``burst_complete``."""
        chunk = min(request.size, DATA_MAX) or DATA_MAX
        starts = range(request.offset, len(data), chunk)[:MAX_BURST_PACKETS]
        packets = []
        for i, start in enumerate(starts):
            seq = (request.seq + 1 + i + (i > 0)) % 0x10000  # + 1, + 3, + 4, ...: see above
            packets.append(
                _reply(
                    request,
                    Opcode.ACK,
                    data[start : start + chunk],
                    seq=seq,
                    offset=start,
                    burst_complete=i == len(starts) - 1,
                )
            )
        return packets
