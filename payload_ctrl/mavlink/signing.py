"""MAVLink 2 signing: the secret key file and the persisted timestamps.

The key file holds the 32-byte secret either as 64 hexadecimal characters (one line) or as 32 raw
bytes. The last signing timestamp is kept in ``<key file>.timestamp`` (decimal text), so that after
a restart our outgoing timestamps never go back (receivers refuse a stream whose timestamp goes
back: replay protection). Timestamps count 10 us units since 2015-01-01 00:00 UTC (MAVLink spec).

What each incoming signed stream may still send is kept in ``<key file>.streams``
(:class:`ReplayGuard`): no packet accepted before a restart is accepted after it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from payload_ctrl.atomic_file import write_text_atomic
from payload_ctrl.errors import ConfigError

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
    required: bool = True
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


def load_key(key_path: Path) -> bytes:
    """Read a signing key file (64 hex characters, or 32 raw bytes).

    Raises
    ------
    ConfigError
        If the file is missing or holds anything else.
    """
    try:
        raw = key_path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"signing key file {key_path}: {exc.strerror}") from exc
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
        If the timestamp file exists but does not hold a non-negative integer.
    """
    path = timestamp_path(key_path)
    try:
        text = path.read_text(encoding="ascii").strip()
    except FileNotFoundError:
        return 0
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"signing timestamp file {path}: {exc}") from exc
    if not text.isdigit():
        raise ConfigError(f"signing timestamp file {path}: not a non-negative integer: {text!r}")
    return int(text)


def store_timestamp(key_path: Path, timestamp: int) -> None:
    """Persist ``timestamp`` next to the key (atomically: synced temporary file, renamed).

    Raises
    ------
    OSError
        It could not be written (the old file is left as it was).
    """
    write_text_atomic(timestamp_path(key_path), f"{int(timestamp)}\n")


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
        If the file exists but cannot be read, holds no line, or a line is not of that form.
    """
    path = streams_path(key_path)
    try:
        text = path.read_text(encoding="ascii")
    except FileNotFoundError:
        return {}, -1
    except (OSError, UnicodeDecodeError) as exc:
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
    """Persist the streams' reservations next to the key (atomically, synced).

    Raises
    ------
    OSError
        They could not be written (the old file is left as it was).
    """
    lines = [f"{a} {b} {c} {ts}" for (a, b, c), ts in sorted(floors.items())]
    if others >= 0:
        lines.append(f"{_OTHERS} {others}")
    write_text_atomic(streams_path(key_path), "\n".join(lines) + "\n")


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


def signing_from_key_file(key_path: Path, *, required: bool, unix_time_s: float) -> SigningConfig:
    """Signing configuration from a key file: start after both the stored timestamp and the clock.

    Parameters
    ----------
    key_path
        The key file.
    required
        Refuse unsigned packets.
    unix_time_s
        The wall clock now (s since 1970), so a fresh install does not start at 2015.
    """
    floors, others = load_stream_floors(key_path)
    highest = max(others, *floors.values(), -1)
    start = max(load_timestamp(key_path) + 1, clock_timestamp(unix_time_s), highest + 1)
    return SigningConfig(
        key=load_key(key_path),
        required=required,
        initial_timestamp=start,
        stream_floors=floors,
        others_floor=others,
        save_streams=partial(store_stream_floors, key_path),
    )
