"""MAVLink 2 signing: the secret key file and the persisted timestamp.

The key file holds the 32-byte secret either as 64 hexadecimal characters (one line) or as 32 raw
bytes. The last signing timestamp is kept in ``<key file>.timestamp`` (decimal text), so that after
a restart our outgoing timestamps never go back (receivers refuse a stream whose timestamp goes
back: replay protection). Timestamps count 10 us units since 2015-01-01 00:00 UTC (MAVLink spec).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from payload_ctrl.errors import ConfigError

KEY_LENGTH = 32
"""Bytes in a MAVLink signing key."""
SIGNING_EPOCH_UNIX_S = 1_420_070_400
"""2015-01-01 00:00:00 UTC as a Unix time (s): the zero of signing timestamps."""
TICKS_PER_S = 100_000
"""Signing timestamp units per second (10 us each)."""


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
    """

    key: bytes
    required: bool = True
    initial_timestamp: int = 0
    link_id: int = 0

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
    """Persist ``timestamp`` next to the key (written to a temporary file, then renamed)."""
    path = timestamp_path(key_path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(f"{int(timestamp)}\n", encoding="ascii")
    os.replace(tmp, path)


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
    start = max(load_timestamp(key_path) + 1, clock_timestamp(unix_time_s))
    return SigningConfig(key=load_key(key_path), required=required, initial_timestamp=start)
