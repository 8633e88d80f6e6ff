"""MAVLink 2 signing: the secret key file and the persisted timestamps.

The key file holds the 32-byte secret either as 64 hexadecimal characters (one line) or as 32 raw
bytes. The last signing timestamp is kept in ``<key file>.timestamp`` (decimal text), so that after
a restart our outgoing timestamps never go back (receivers refuse a stream whose timestamp goes
back: replay protection). Timestamps count 10 us units since 2015-01-01 00:00 UTC (MAVLink spec).

What each incoming signed stream may still send is kept in ``<key file>.streams``
(:class:`ReplayGuard`): no packet accepted before a restart is accepted after it.

Who may change these files is checked as ssh checks a private key: a file that others can write
(group- or world-writable), or that belongs to someone other than the user running (or root), is
refused; a key that others can read is warned about. The files written beside the key are
created with mode 0600.
"""

from __future__ import annotations

import errno
import logging
import os
import pwd
import stat
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from payload_ctrl.atomic_file import write_text_atomic
from payload_ctrl.errors import ConfigError

log = logging.getLogger(__name__)

KEY_LENGTH = 32
"""Bytes in a MAVLink signing key."""
SIGNING_EPOCH_UNIX_S = 1_420_070_400
"""2015-01-01 00:00:00 UTC as a Unix time (s): the zero of signing timestamps."""
TICKS_PER_S = 100_000
"""Signing timestamp units per second (10 us each)."""
RESERVE_TICKS = 2 * TICKS_PER_S
"""How far (2 s of timestamp) beyond an accepted timestamp a stream's reservation is written."""
MAX_STREAMS = 64
"""Streams kept by name in the streams file; beyond, the lowest reservations share one floor."""

StreamKey = tuple[int, int, int]
"""A signed stream as the MAVLink spec keys it: (link id, sender's sysid, sender's compid)."""
StreamSaver = Callable[[Mapping[StreamKey, int], int], None]
"""Writes the reservations (stream -> timestamp) and the floor of all other streams, durably."""
Warn = Callable[[str, str], None]
"""Told a warning about a signing file that is used all the same: what (naming the file), and
the fix."""
FILE_MODE = 0o600
"""The permission bits of the files written beside the key, and what a key file should have."""
OTHERS_WRITE = stat.S_IWGRP | stat.S_IWOTH
"""Bits that let others change a signing file: the file is refused."""
OTHERS_READ = stat.S_IRGRP | stat.S_IROTH
"""Bits that let others read the key: a warning."""


class KeyFileError(ConfigError):
    """A signing file (the key, or the timestamp or streams file beside it) that is not used.

    ``reason`` says what is wrong, naming the file; ``fix`` what to do.
    """

    def __init__(self, reason: str, fix: str) -> None:
        super().__init__(f"{reason}; fix: {fix}")
        self.reason = reason
        self.fix = fix


@dataclass(frozen=True, slots=True)
class SigningConfig:
    """How the link signs and checks packets.

    Attributes
    ----------
    key
        The 32-byte shared secret.
    required
        True: unsigned and wrongly signed packets are refused (counted). False: outgoing packets
        are signed, unsigned incoming ones accepted (wrongly signed ones are still refused).
    initial_timestamp
        Signing timestamp to start from (10 us units since 2015-01-01).
    link_id
        Our link id in the signature block (0-255).
    stream_floors
        Per incoming stream, the timestamp it must exceed (what an earlier run reserved).
    others_floor
        The timestamp streams not in ``stream_floors`` must exceed.
    save_streams
        Where the reservations go before a timestamp above them is accepted; None keeps them in
        memory only (then a replay after a restart is refused only by the spec's 60 s rule).
    """

    key: bytes
    required: bool
    initial_timestamp: int = 0
    link_id: int = 0
    stream_floors: Mapping[StreamKey, int] = field(default_factory=dict)
    others_floor: int = -1
    save_streams: StreamSaver | None = None

    def __post_init__(self) -> None:
        if len(self.key) != KEY_LENGTH:
            raise ConfigError(f"signing key must be {KEY_LENGTH} bytes, got {len(self.key)}")
        if not 0 <= self.link_id <= 255:
            raise ConfigError(f"signing link_id must be 0-255, got {self.link_id}")
        if self.initial_timestamp < 0:
            raise ConfigError("signing initial_timestamp must not be negative")


def timestamp_path(key_path: Path) -> Path:
    """Where the timestamp of the key at ``key_path`` is persisted."""
    return key_path.with_name(key_path.name + ".timestamp")


def _login(uid: int) -> str:
    """The user name of ``uid``, or the number when it has none."""
    try:
        return pwd.getpwuid(uid).pw_name
    except KeyError:
        return str(uid)


def _user(uid: int) -> str:
    """``uid 1000 (alice)``, or ``uid 1000`` for a uid without a name."""
    name = _login(uid)
    return f"uid {uid}" if name == str(uid) else f"uid {uid} ({name})"


def _classes(bits: int, group: int, world: int) -> str:
    """Who ``bits`` open a file to: "group-", "world-" or "group- and world-"."""
    return " and ".join(name for bit, name in ((group, "group-"), (world, "world-")) if bits & bit)


def unsafe_file(path: Path, what: str, mode: int, owner: int, user: int) -> KeyFileError | None:
    """Why the signing file ``path`` (of ``mode`` and ``owner``) must not be trusted by ``user``,
    or None: others can write it (group- or world-writable), or it belongs to someone other than
    ``user`` or root (ssh's rule for the files of a key)."""
    bits = stat.S_IMODE(mode)
    if bits & OTHERS_WRITE:
        who = _classes(bits, stat.S_IWGRP, stat.S_IWOTH)
        return KeyFileError(
            f"{what} {path} has mode {bits:04o} ({who}writable): others can change it",
            f"chmod 600 {path}",
        )
    if owner not in (user, 0):
        return KeyFileError(
            f"{what} {path} belongs to {_user(owner)}, not to {_user(user)} running payload-ctrl"
            f"{'' if user == 0 else ' (nor to root)'}: its owner can change it",
            f"chown {_login(user)} {path} && chmod 600 {path}, or run payload-ctrl as its owner",
        )
    return None


def readable_by_others(path: Path, what: str, mode: int) -> str:
    """What is wrong when others (group or world) can read the file ``path`` of ``mode``, or ""
    (the fix is ``chmod 600 PATH``)."""
    bits = stat.S_IMODE(mode)
    if not bits & OTHERS_READ:
        return ""
    who = _classes(bits, stat.S_IRGRP, stat.S_IROTH)
    return f"{what} {path} has mode {bits:04o} ({who}readable): others can read it"


def _unreadable(path: Path, what: str, exc: OSError) -> KeyFileError:
    """The error of a signing file that cannot be read, with what to do about ``exc``."""
    if exc.errno == errno.ENOENT:
        fix = (
            f"create it ({2 * KEY_LENGTH} hex characters or {KEY_LENGTH} bytes, mode 600:"
            " docs/operations.md, Signing) or correct mavlink.signing_key_file"
        )
    elif exc.errno in (errno.EACCES, errno.EPERM):
        fix = "run payload-ctrl as the file's owner (the service user), or correct its owner"
    else:
        fix = "correct mavlink.signing_key_file"
    return KeyFileError(f"{what} {path}: {exc.strerror or exc}", fix)


def _read_checked(path: Path, what: str, warn: Warn | None = None) -> bytes:
    """The bytes of ``path`` once its mode and owner are safe (``unsafe_file``); the file is
    opened once, so the file checked is the file read. ``warn`` (given for the key) is told when
    others can read it.

    Raises
    ------
    FileNotFoundError
        It is not there (for the caller to decide whether that is an error).
    KeyFileError
        It cannot be read, is not a regular file, or its mode or owner are unsafe.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise _unreadable(path, what, exc) from exc
    try:
        status = os.fstat(fd)
        if not stat.S_ISREG(status.st_mode):
            raise KeyFileError(f"{what} {path} is not a regular file", "correct its path")
        refusal = unsafe_file(path, what, status.st_mode, status.st_uid, os.geteuid())
        if refusal is not None:
            raise refusal
    except BaseException:
        os.close(fd)
        raise
    with os.fdopen(fd, "rb") as file:
        if warn is not None and (warning := readable_by_others(path, what, status.st_mode)):
            warn(warning, f"chmod 600 {path}")
        try:
            return file.read()
        except OSError as exc:
            raise _unreadable(path, what, exc) from exc


def _log_warning(reason: str, fix: str) -> None:
    log.warning("%s; fix: %s", reason, fix)


def load_key(key_path: Path, warn: Warn | None = None) -> bytes:
    """Read a signing key file (64 hex characters, or 32 raw bytes).

    ``warn`` is told when others can read the key (it is used all the same).

    Raises
    ------
    KeyFileError
        If the file is missing or unreadable, or others can change it (``unsafe_file``).
    ConfigError
        If it holds anything else than a key.
    """
    try:
        raw = _read_checked(key_path, "signing key file", warn)
    except FileNotFoundError as exc:
        raise _unreadable(key_path, "signing key file", exc) from exc
    text = raw.strip()
    if len(text) == 2 * KEY_LENGTH:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    if len(raw) == KEY_LENGTH:
        return raw
    raise ConfigError(
        f"signing key file {key_path}: expected {2 * KEY_LENGTH} hex characters "
        f"or {KEY_LENGTH} raw bytes"
    )


def clock_timestamp(unix_time_s: float) -> int:
    """Signing timestamp (10 us units since 2015-01-01) of a Unix time (s)."""
    return max(0, int((unix_time_s - SIGNING_EPOCH_UNIX_S) * TICKS_PER_S))


def load_timestamp(key_path: Path) -> int:
    """The persisted timestamp of the key at ``key_path``; 0 if none was stored yet.

    Raises
    ------
    ConfigError
        If the timestamp file exists but does not hold a non-negative integer, cannot be read,
        or others can change it (``KeyFileError``).
    """
    path = timestamp_path(key_path)
    try:
        text = _read_checked(path, "signing timestamp file").decode("ascii").strip()
    except FileNotFoundError:
        return 0
    except UnicodeDecodeError as exc:
        raise ConfigError(f"signing timestamp file {path}: {exc}") from exc
    if not text.isdigit():
        raise ConfigError(f"signing timestamp file {path}: not a non-negative integer: {text!r}")
    return int(text)


def store_timestamp(key_path: Path, timestamp: int) -> None:
    """Persist ``timestamp`` next to the key (atomically: synced temporary file, renamed; mode
    0600).

    Raises
    ------
    OSError
        It could not be written (the old file is left as it was).
    """
    write_text_atomic(timestamp_path(key_path), f"{int(timestamp)}\n", mode=FILE_MODE)


def streams_path(key_path: Path) -> Path:
    """Where the incoming streams' reservations for the key at ``key_path`` are persisted."""
    return key_path.with_name(key_path.name + ".streams")


_OTHERS = "*"
"""The streams file's name for the floor of every stream not listed."""


def load_stream_floors(key_path: Path) -> tuple[dict[StreamKey, int], int]:
    """The persisted reservations of the key at ``key_path``: per stream, and for all others.

    The file has one line per stream, ``LINK SYSID COMPID TIMESTAMP``, and, once streams were
    folded together, one ``* TIMESTAMP`` line; no file means nothing was accepted yet
    (``({}, -1)``). Written files always hold a line: an empty one is damaged.

    Raises
    ------
    ConfigError
        If the file exists but cannot be read, holds no line, or a line is not of that form, or
        others can change it (``KeyFileError``).
    """
    path = streams_path(key_path)
    try:
        text = _read_checked(path, "signing streams file").decode("ascii")
    except FileNotFoundError:
        return {}, -1
    except UnicodeDecodeError as exc:
        raise ConfigError(f"signing streams file {path}: {exc}") from exc
    floors: dict[StreamKey, int] = {}
    others = -1
    for number, line in enumerate(text.splitlines(), start=1):
        words = line.split()
        if not words:
            continue
        if len(words) == 2 and words[0] == _OTHERS and words[1].isdigit():
            others = max(others, int(words[1]))
            continue
        if len(words) != 4 or not all(w.isdigit() for w in words) or max(map(int, words[:3])) > 255:
            raise ConfigError(
                f"signing streams file {path} line {number}: expected 'LINK SYSID COMPID "
                f"TIMESTAMP' (numbers, ids 0-255) or '* TIMESTAMP', got {line.strip()!r}"
            )
        link, sysid, compid, timestamp = (int(w) for w in words)
        floors[(link, sysid, compid)] = timestamp
    if not floors and others < 0:
        raise ConfigError(
            f"signing streams file {path} is empty (damaged); deleting it starts without the "
            "streams' reservations (a packet from before could then replay within 60 s)"
        )
    return floors, others


def store_stream_floors(key_path: Path, floors: Mapping[StreamKey, int], others: int) -> None:
    """Persist the streams' reservations next to the key (atomically, synced; mode 0600).

    Raises
    ------
    OSError
        They could not be written (the old file is left as it was).
    """
    lines = [f"{a} {b} {c} {ts}" for (a, b, c), ts in sorted(floors.items())]
    if others >= 0:
        lines.append(f"{_OTHERS} {others}")
    write_text_atomic(streams_path(key_path), "\n".join(lines) + "\n", mode=FILE_MODE)


class ReplayGuard:
    """Which signed timestamps each incoming stream may still send, across restarts.

    A correctly signed packet is accepted only above every timestamp accepted from its stream
    before, in this run (``last``) or an earlier one (the floors loaded at start). So that a crash
    cannot lose an accepted timestamp, a timestamp above the stream's reservation on disk is
    accepted only after a new reservation ``RESERVE_TICKS`` beyond it has been saved: after a
    restart the stream must pass that. Our own first timestamp starts above every reservation,
    and senders that follow the spec take it over, so they pass at once. The spec's own rule (a
    new stream at most 60 s behind our timestamp) is the codec's.

    A save that fails (full disk, read-only file system) does not refuse the packet (a STOP must
    still get through): it is counted in ``save_errors`` with its reason in ``last_error``, and
    retried at the next reservation; what was accepted meanwhile is not protected across a
    restart.

    Parameters
    ----------
    floors, others_floor
        Per stream and for every other stream, the timestamp a packet must exceed.
    save
        Writes the reservations (and the floor of the streams no longer named); None: memory only.
    """

    def __init__(
        self,
        floors: Mapping[StreamKey, int] | None = None,
        others_floor: int = -1,
        save: StreamSaver | None = None,
    ) -> None:
        self._floors: dict[StreamKey, int] = dict(floors or {})
        self._others_floor = others_floor
        self._reserved = dict(self._floors)
        self._reserved_others = others_floor
        self._last: dict[StreamKey, int] = {}
        self._save = save
        self.save_errors = 0
        """Reservations that could not be written."""
        self.last_error = ""
        """Why the latest of them failed."""

    def is_new(self, stream: StreamKey) -> bool:
        """Whether nothing was accepted from ``stream`` in this run yet."""
        return stream not in self._last

    def admits(self, stream: StreamKey, timestamp: int) -> bool:
        """Whether ``timestamp`` is above everything ``stream`` was accepted at, or reserved."""
        last = self._last.get(stream)
        if last is None:
            last = self._floors.get(stream, self._others_floor)
        return timestamp > last

    def accept(self, stream: StreamKey, timestamp: int) -> None:
        """Record an accepted (verified, admitted) timestamp; reserve beyond it first if needed."""
        if timestamp > self._reserved.get(stream, self._reserved_others):
            self._reserved[stream] = timestamp + RESERVE_TICKS
            self._reserved_others = _fold_lowest(self._reserved, self._reserved_others, MAX_STREAMS)
            if self._save is not None:
                try:
                    self._save(self._reserved, self._reserved_others)
                except OSError as exc:
                    self.save_errors += 1
                    self.last_error = str(exc)
        self._last[stream] = timestamp
        if len(self._last) > MAX_STREAMS:  # bounded: the floors keep what is forgotten here
            oldest = next(iter(self._last))
            floor = self._floors.get(oldest, self._others_floor)
            self._floors[oldest] = max(floor, self._last.pop(oldest))
            self._others_floor = _fold_lowest(self._floors, self._others_floor, MAX_STREAMS)


def _fold_lowest(table: dict[StreamKey, int], others: int, size: int) -> int:
    """Keep ``table`` to ``size`` streams: the lowest one's timestamp joins the floor of others."""
    if len(table) <= size:
        return others
    lowest = min(table, key=table.__getitem__)
    return max(others, table.pop(lowest))


def signing_from_key_file(
    key_path: Path, *, required: bool, unix_time_s: float, warn: Warn | None = None
) -> SigningConfig:
    """Signing configuration from a key file: start after both the stored timestamp and the clock.

    Parameters
    ----------
    key_path
        The key file.
    required
        Refuse unsigned packets.
    unix_time_s
        The wall clock now (s since 1970), so a fresh install does not start at 2015.
    warn
        Told when others can read the key; None: a log warning.

    Raises
    ------
    ConfigError
        The key, or the timestamp or streams file beside it, cannot be used (``KeyFileError``:
        missing, unreadable, or others can change it; or what they hold is not of their form).
    """
    key = load_key(key_path, _log_warning if warn is None else warn)
    floors, others = load_stream_floors(key_path)
    highest = max(others, *floors.values(), -1)
    start = max(load_timestamp(key_path) + 1, clock_timestamp(unix_time_s), highest + 1)
    return SigningConfig(
        key=key,
        required=required,
        initial_timestamp=start,
        stream_floors=floors,
        others_floor=others,
        save_streams=partial(store_stream_floors, key_path),
    )
