"""Signing key file, persisted timestamp, and the incoming streams' reservations."""

import os
import stat
from collections.abc import Iterator, Mapping
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from payload_ctrl.errors import ConfigError
from payload_ctrl.mavlink.signing import (
    MAX_STREAMS,
    RESERVE_TICKS,
    KeyFileError,
    ReplayGuard,
    StreamKey,
    clock_timestamp,
    load_key,
    load_stream_floors,
    load_timestamp,
    signing_from_key_file,
    store_stream_floors,
    store_timestamp,
    streams_path,
    timestamp_path,
    unsafe_file,
)
from tests.settings import signing_config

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
        signing_config(bytes(16))
    with pytest.raises(ConfigError):
        signing_config(KEY, link_id=256)


# ---------------------------------------------------------------- who may change the files


def key_file(folder: Path, mode: int) -> Path:
    path = folder / "k.key"
    path.write_bytes(KEY)
    os.chmod(path, mode)
    return path


@pytest.mark.parametrize("mode", [0o666, 0o620, 0o602, 0o660], ids=lambda m: f"{m:04o}")
def test_a_key_that_others_can_write_is_refused_naming_its_mode_and_the_fix(
    tmp_path: Path, mode: int
) -> None:
    path = key_file(tmp_path, mode)
    with pytest.raises(KeyFileError) as refused:
        load_key(path)
    assert str(refused.value).startswith(f"signing key file {path} has mode {mode:04o} (")
    assert "writable): others can change it" in refused.value.reason
    assert refused.value.fix == f"chmod 600 {path}"
    with pytest.raises(KeyFileError):  # the run's way in refuses it too
        signing_from_key_file(path, required=True, unix_time_s=1_700_000_000.0)


@pytest.mark.parametrize("beside", [timestamp_path, streams_path])
def test_files_beside_the_key_that_others_can_write_are_refused(tmp_path: Path, beside) -> None:
    path = key_file(tmp_path, 0o600)
    store_timestamp(path, 5)
    store_stream_floors(path, {STREAM: 7}, -1)
    os.chmod(beside(path), 0o646)
    with pytest.raises(KeyFileError, match=f"{beside(path)} has mode 0646 \\(world-writable\\)"):
        signing_from_key_file(path, required=True, unix_time_s=1_700_000_000.0)


def test_a_key_others_can_read_is_used_with_a_warning_and_the_fix(tmp_path: Path) -> None:
    path = key_file(tmp_path, 0o640)
    warnings: list[tuple[str, str]] = []
    assert load_key(path, lambda reason, fix: warnings.append((reason, fix))) == KEY
    assert warnings == [
        (
            f"signing key file {path} has mode 0640 (group-readable): others can read it",
            f"chmod 600 {path}",
        )
    ]
    warnings.clear()
    os.chmod(path, 0o600)
    assert load_key(path, lambda reason, fix: warnings.append((reason, fix))) == KEY
    assert warnings == []


def test_only_the_user_running_or_root_may_own_the_files() -> None:
    path = Path("/k.key")
    assert unsafe_file(path, "signing key file", 0o100600, 1000, 1000) is None
    assert unsafe_file(path, "signing key file", 0o100600, 0, 1000) is None  # as ssh: root's
    refusal = unsafe_file(path, "signing key file", 0o100600, 4242, 1000)
    assert refusal is not None
    assert refusal.reason.startswith("signing key file /k.key belongs to uid 4242, not to uid 1000")
    assert refusal.fix.startswith("chown ") and "chmod 600 /k.key" in refusal.fix


@pytest.mark.skipif(os.geteuid() != 0, reason="giving a file away needs root")
def test_a_key_of_another_user_is_refused(tmp_path: Path) -> None:
    path = key_file(tmp_path, 0o600)
    os.chown(path, 4242, -1)
    with pytest.raises(KeyFileError, match="belongs to uid 4242"):
        load_key(path)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.integers(0, 0o777))
def test_any_mode_others_can_write_is_refused_and_only_those(tmp_path_factory, mode: int) -> None:
    folder = tmp_path_factory.mktemp("key")
    path = key_file(folder, mode | stat.S_IRUSR)  # the owner can read it (root reads anyway)
    warnings: list[str] = []
    if mode & 0o022:
        with pytest.raises(KeyFileError, match=f"mode {mode | 0o400:04o}"):
            load_key(path, lambda reason, _fix: warnings.append(reason))
    else:
        assert load_key(path, lambda reason, _fix: warnings.append(reason)) == KEY
        assert len(warnings) == (1 if mode & 0o044 else 0)


@pytest.fixture
def open_umask() -> Iterator[None]:
    """A umask that takes nothing away: files are created as their code asks."""
    old = os.umask(0)
    try:
        yield
    finally:
        os.umask(old)


@pytest.mark.usefixtures("open_umask")
def test_every_file_written_beside_the_key_is_0600(tmp_path: Path) -> None:
    path = key_file(tmp_path, 0o600)
    store_timestamp(path, 5)
    store_stream_floors(path, {STREAM: 7}, -1)
    assert stat.S_IMODE(timestamp_path(path).stat().st_mode) == 0o600
    assert stat.S_IMODE(streams_path(path).stat().st_mode) == 0o600
    os.chmod(timestamp_path(path), 0o644)  # as an earlier version left it
    store_timestamp(path, 6)
    assert stat.S_IMODE(timestamp_path(path).stat().st_mode) == 0o600
    assert load_timestamp(path) == 6


def test_a_missing_key_says_so_and_what_to_do(tmp_path: Path) -> None:
    path = tmp_path / "absent.key"
    with pytest.raises(KeyFileError) as refused:
        load_key(path)
    assert refused.value.reason == f"signing key file {path}: No such file or directory"
    assert refused.value.fix.startswith("create it (64 hex characters or 32 bytes, mode 600")
    with pytest.raises(KeyFileError, match="is not a regular file"):
        load_key(tmp_path)


# ---------------------------------------------------------------- streams across a restart

STREAM = (0, 255, 190)


def test_streams_file_round_trip_and_bad_lines_name_the_file(tmp_path: Path) -> None:
    key = tmp_path / "k.key"
    assert load_stream_floors(key) == ({}, -1)
    store_stream_floors(key, {STREAM: 7, (3, 1, 1): 9}, 4)
    assert streams_path(key).name == "k.key.streams"
    assert load_stream_floors(key) == ({STREAM: 7, (3, 1, 1): 9}, 4)
    for bad in ("0 255 190", "0 256 190 5", "0 1000 190 5", "x 1 1 5", "* -3"):
        streams_path(key).write_text(bad + "\n")
        with pytest.raises(ConfigError, match=r"k\.key\.streams line 1"):
            load_stream_floors(key)
    streams_path(key).write_text("")
    with pytest.raises(ConfigError, match=r"k\.key\.streams is empty"):
        load_stream_floors(key)


def test_an_accepted_timestamp_is_reserved_on_disk_before_it_is_accepted(tmp_path: Path) -> None:
    key = tmp_path / "k.key"
    saved: list[dict[StreamKey, int]] = []

    def save(floors: Mapping[StreamKey, int], others: int) -> None:
        saved.append(dict(floors))
        store_stream_floors(key, floors, others)

    guard = ReplayGuard(save=save)
    assert guard.admits(STREAM, 1000)
    guard.accept(STREAM, 1000)
    assert saved == [{STREAM: 1000 + RESERVE_TICKS}]
    for ts in range(1001, 1100):  # within the reservation: no more writes
        assert guard.admits(STREAM, ts)
        guard.accept(STREAM, ts)
    assert len(saved) == 1 and not guard.admits(STREAM, 1099)
    # killed here: the next run starts from the file alone
    floors, others = load_stream_floors(key)
    after = ReplayGuard(floors, others)
    assert not any(after.admits(STREAM, ts) for ts in (1000, 1099, 1000 + RESERVE_TICKS))
    assert after.admits(STREAM, 1001 + RESERVE_TICKS)
    assert after.admits((0, 255, 191), 5)  # another stream: nothing of it was ever accepted


def test_a_failed_reservation_is_counted_and_the_packet_still_accepted() -> None:
    calls = []

    def broken(floors: Mapping[StreamKey, int], others: int) -> None:
        calls.append(dict(floors))
        raise OSError(30, "Read-only file system")

    guard = ReplayGuard(save=broken)
    guard.accept(STREAM, 10)
    guard.accept(STREAM, 11)  # within the (unsaved) reservation: not retried on every packet
    assert (guard.save_errors, len(calls)) == (1, 1)
    assert "Read-only" in guard.last_error
    guard.accept(STREAM, 11 + RESERVE_TICKS)
    assert (guard.save_errors, len(calls)) == (2, 2)


def test_many_streams_stay_bounded_and_none_is_forgotten() -> None:
    saved: list[tuple[dict[StreamKey, int], int]] = []
    guard = ReplayGuard(save=lambda f, o: saved.append((dict(f), o)))
    streams = [(0, sysid, 1) for sysid in range(1, 201)]
    for ts, stream in enumerate(streams, start=1):
        guard.accept(stream, ts * 10)
    floors, others = saved[-1]
    assert len(floors) <= MAX_STREAMS
    after = ReplayGuard(floors, others)
    for ts, stream in enumerate(streams, start=1):  # after a restart: every one is refused
        assert not after.admits(stream, ts * 10)
        assert not guard.admits(stream, ts * 10)  # and in this run


def test_the_start_is_also_after_every_reservation(tmp_path: Path) -> None:
    key = tmp_path / "k.key"
    key.write_bytes(KEY)
    now = 1_700_000_000.0
    store_stream_floors(key, {STREAM: clock_timestamp(now) + 500}, clock_timestamp(now) + 700)
    config = signing_from_key_file(key, required=True, unix_time_s=now)
    assert config.initial_timestamp == clock_timestamp(now) + 701
    assert config.stream_floors == {STREAM: clock_timestamp(now) + 500}
    assert config.save_streams is not None


@settings(max_examples=200, derandomize=True, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.sampled_from([(0, 1, 1), (0, 255, 190), (1, 255, 190)]), st.integers(1, 10**6)
        ),
        max_size=60,
    ),
    st.integers(0, 60),
)
def test_nothing_accepted_before_a_crash_is_admitted_after_it(
    packets: list[tuple[StreamKey, int]], crash_at: int
) -> None:
    """Whatever was accepted, killed at any point: the next run refuses all of it."""
    disk: list[tuple[dict[StreamKey, int], int]] = [({}, -1)]
    guard = ReplayGuard(save=lambda f, o: disk.append((dict(f), o)))
    accepted = []
    for stream, ts in packets[:crash_at]:
        if guard.admits(stream, ts):
            guard.accept(stream, ts)
            accepted.append((stream, ts))
    after = ReplayGuard(*disk[-1])
    assert not [(s, ts) for s, ts in accepted if after.admits(s, ts)]
