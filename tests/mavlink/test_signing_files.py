"""Signing key file and persisted timestamp."""

from pathlib import Path

import pytest

from payload_ctrl.errors import ConfigError
from payload_ctrl.mavlink.signing import (
    SigningConfig,
    clock_timestamp,
    load_key,
    load_timestamp,
    signing_from_key_file,
    store_timestamp,
    timestamp_path,
)

KEY = bytes(range(32))


def test_key_as_hex_text_or_raw_bytes(tmp_path: Path) -> None:
    hex_file, raw_file = tmp_path / "hex.key", tmp_path / "raw.key"
    hex_file.write_text(KEY.hex().upper() + "\n")
    raw_file.write_bytes(KEY)
    assert load_key(hex_file) == KEY
    assert load_key(raw_file) == KEY


@pytest.mark.parametrize("content", [b"", b"abc", b"zz" * 32, bytes(31), bytes(33)])
def test_bad_key_files_are_refused(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "bad.key"
    path.write_bytes(content)
    with pytest.raises(ConfigError):
        load_key(path)
    with pytest.raises(ConfigError):
        load_key(tmp_path / "missing.key")


def test_timestamp_round_trip_and_bad_file(tmp_path: Path) -> None:
    key = tmp_path / "k.key"
    assert load_timestamp(key) == 0
    store_timestamp(key, 123456789)
    assert timestamp_path(key).name == "k.key.timestamp"
    assert load_timestamp(key) == 123456789
    timestamp_path(key).write_text("-5")
    with pytest.raises(ConfigError):
        load_timestamp(key)


def test_start_is_after_both_the_stored_timestamp_and_the_clock(tmp_path: Path) -> None:
    key = tmp_path / "k.key"
    key.write_bytes(KEY)
    now = 1_700_000_000.0
    assert signing_from_key_file(key, required=True, unix_time_s=now).initial_timestamp == (
        clock_timestamp(now)
    )
    store_timestamp(key, clock_timestamp(now) + 10**9)  # a clock that went back
    config = signing_from_key_file(key, required=False, unix_time_s=now)
    assert config.initial_timestamp == clock_timestamp(now) + 10**9 + 1
    assert not config.required


def test_clock_timestamp_counts_10_us_since_2015() -> None:
    assert clock_timestamp(1_420_070_400.0) == 0
    assert clock_timestamp(1_420_070_401.5) == 150_000
    assert clock_timestamp(0.0) == 0


def test_config_is_checked() -> None:
    with pytest.raises(ConfigError):
        SigningConfig(bytes(16))
    with pytest.raises(ConfigError):
        SigningConfig(KEY, link_id=256)
