"""Recording: .tlog readable by pymavlink's own log reader, .board records round-trip; flushes
follow the monotonic clock, whatever the wall clock does."""

import os
import select
import signal
import subprocess
import sys
import time
import tty
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from payload_ctrl.app.recording import (
    FROM_BOARD,
    TO_BOARD,
    WALL_STEP,
    iter_board_log,
    read_board_log,
    read_tlog,
    split_mavlink,
    wall_step_us,
)
from payload_ctrl.tools.demo import stop_process
from tests.app.parked import park_status, parked_process
from tests.settings import recorder


def packets() -> list[bytes]:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    return [
        mavlink2.MAVLink_attitude_message(k * 10, 0.01 * k, 0.0, 0.0, 0.0, 0.0, 0.0).pack(mav)
        for k in range(5)
    ]


def test_tlog_is_read_by_pymavlink_with_its_timestamps(tmp_path: Path):
    rec = recorder(tmp_path / "run")
    for k, p in enumerate(packets()):
        rec.mavlink(1_700_000_000.0 + k * 0.5, p)
    rec.close()
    log = mavutil.mavlink_connection(str(tmp_path / "run.tlog"), dialect="common")
    seen = []
    while (msg := log.recv_match(type="ATTITUDE")) is not None:
        seen.append((round(msg._timestamp - 1_700_000_000.0, 3), msg.time_boot_ms))
    assert seen == [(0.0, 0), (0.5, 10), (1.0, 20), (1.5, 30), (2.0, 40)]
    assert [p for _, p in read_tlog(tmp_path / "run.tlog")] == packets()


def test_board_log_round_trips_and_skips_a_torn_last_record(tmp_path: Path):
    rec = recorder(tmp_path / "run")
    rec.board(10.0, TO_BOARD, b"b\x05\xa0\x01\x02\x03")
    rec.board(10.5, FROM_BOARD, bytes(range(40)))
    rec.close()
    path = tmp_path / "run.board"
    path.write_bytes(path.read_bytes() + b"\x00\x00\x00\x01")  # a kill mid-write
    records = list(read_board_log(path))
    assert [(r.time_us, r.direction, r.data) for r in records] == [
        (10_000_000, TO_BOARD, b"b\x05\xa0\x01\x02\x03"),
        (10_500_000, FROM_BOARD, bytes(range(40))),
    ]


class SteppedClock:
    """A clock set by hand (s)."""

    def __init__(self, now: float) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now


def on_disk(path: Path) -> int:
    """Bytes of ``path`` the operating system has (what a SIGKILL would leave)."""
    return path.stat().st_size


def test_data_reaches_the_file_within_the_flush_interval(tmp_path: Path):
    clock = SteppedClock(50.0)
    rec = recorder(tmp_path / "run", flush_interval_s=1.0, clock=clock)
    rec.mavlink(1_700_000_000.0, packets()[0])  # first write flushes (nothing flushed yet)
    clock.now += 0.2
    rec.mavlink(1_700_000_000.2, packets()[1])
    assert on_disk(tmp_path / "run.tlog") == 8 + len(packets()[0])
    clock.now += 1.1
    rec.mavlink(1_700_000_001.3, packets()[2])
    assert on_disk(tmp_path / "run.tlog") == sum(8 + len(p) for p in packets()[:3])
    rec.close()


def test_a_wall_clock_stepped_back_an_hour_still_flushes_within_the_interval(tmp_path: Path):
    """The records keep the stamps they are given; the flushes follow the monotonic clock."""
    clock = SteppedClock(50.0)
    rec = recorder(tmp_path / "run", flush_interval_s=0.5, clock=clock)
    wall = 1_700_000_000.0
    rec.board(wall, FROM_BOARD, b"before")
    wall -= 3600.0  # NTP, a GPS fix, an operator's `date`: the wall clock goes back an hour
    for k in range(3):
        clock.now += 0.3
        rec.board(wall + 0.3 * k, FROM_BOARD, b"after%d" % k)
    assert on_disk(tmp_path / "run.board") == 3 * (11 + 6)  # flushed 0.6 s after the first
    clock.now += 0.6
    rec.flush_if_due()  # the loop's own call: no record needed
    assert [r.data for r in read_board_log(tmp_path / "run.board")] == [
        b"before",
        b"after0",
        b"after1",
        b"after2",
    ]
    assert [r.time_us for r in read_board_log(tmp_path / "run.board")][1] == int(wall * 1e6)
    rec.close()


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(0.0, 2.0),  # monotonic seconds before the record
            st.floats(-7200.0, 7200.0),  # the wall clock's step, back or forward
        ),
        min_size=1,
        max_size=30,
    ),
    st.sampled_from([0.01, 0.1, 0.5, 1.0]),
)
def test_nothing_waits_longer_than_the_interval_whatever_the_wall_clock_does(
    tmp_path_factory, steps: list[tuple[float, float]], interval_s: float
):
    path = tmp_path_factory.mktemp("rec") / "run"
    clock = SteppedClock(1000.0)
    rec = recorder(path, flush_interval_s=interval_s, clock=clock)
    wall = 1_700_000_000.0
    written: list[tuple[float, int]] = []  # (monotonic time, file size after the record)
    for wait_s, step_s in steps:
        clock.now += wait_s
        wall += step_s
        rec.board(wall, TO_BOARD, b"frame")
        written.append((clock.now, (len(written) + 1) * (11 + 5)))
        rec.flush_if_due()
        due = [size for t, size in written if t + interval_s <= clock.now]
        assert on_disk(path.with_suffix(".board")) >= max(due, default=0)
    rec.close()


def test_every_packet_the_splitter_frames_is_read_back_v1_and_unchecked_ones_too(tmp_path: Path):
    v1 = bytes([0xFE, 2, 0, 1, 1, 0, 0xAA, 0xBB, 0x12, 0x34])  # MAVLink 1 framing, CRC unchecked
    bad_crc = packets()[0][:-1] + bytes([packets()[0][-1] ^ 0xFF])
    stream = packets()[1] + b"\x00junk" + v1 + bad_crc + packets()[2]
    framed, rest, skipped = split_mavlink(stream)
    assert framed == [packets()[1], v1, bad_crc, packets()[2]]
    assert (rest, skipped) == (b"", 5)
    rec = recorder(tmp_path / "run")
    for p in framed:
        rec.mavlink(1_700_000_000.0, p)
    rec.close()
    assert [p for _, p in read_tlog(tmp_path / "run.tlog")] == framed


@settings(max_examples=200)
@given(st.lists(st.binary(max_size=80), max_size=8))
def test_whatever_arrives_is_recorded_and_read_back_in_whole(tmp_path_factory, chunks):
    path = tmp_path_factory.mktemp("rec") / "run"
    rec = recorder(path)
    framed: list[bytes] = []
    for chunk in chunks:  # one datagram each, as the process records them
        packets_in, _rest, _skipped = split_mavlink(chunk)
        framed += packets_in
        for p in packets_in:
            rec.mavlink(1_700_000_000.0, p)
    rec.close()
    assert [p for _, p in read_tlog(path.with_suffix(".tlog"))] == framed


def test_the_process_flushes_the_board_recording_after_the_wall_clock_stepped_back(
    tmp_path: Path,
):
    """Before: the flushes followed the wall clock, so after a step back of an hour the .board
    file got only what filled the buffer (8 KB): a SIGKILL lost 1.6 s of the board's frames."""
    offset_s = 0.0
    with parked_process(tmp_path, wall=lambda: time.time() + offset_s) as parked:
        interval_s = parked.process.config.log.flush_interval_s
        offset_s = -3600.0
        marker = b"frames after the step"
        os.write(parked.master, park_status() + marker)
        sent = time.monotonic()
        # the board keeps reporting; nothing of it is needed for the marker to reach the disk
        parked.step_until(lambda: time.monotonic() - sent > interval_s + 0.3, timeout_s=5.0)
        assert marker in (tmp_path / "rec.board").read_bytes()  # not closed: as a kill leaves it


def test_a_sigkill_after_the_wall_clock_stepped_back_loses_at_most_the_interval(
    tmp_path: Path,
):
    """The real process (its wall clock stepped back an hour), SIGKILLed: what the board sent
    more than ``flush_interval_s`` before the kill is in the .board file; the step is a marker
    and changes no time stamp (before: the records took the wall clock's step)."""
    interval_s = 0.2
    config = tmp_path / "payload-ctrl.toml"
    config.write_text(f"[log]\nflush_interval_s = {interval_s}\n")
    master, slave = os.openpty()
    tty.setraw(slave)
    argv = [str(config), os.ttyname(slave), str(tmp_path / "rec"), "1.0"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "tests.app.wall_stepped_run", *argv],
        stdout=subprocess.PIPE,
        text=True,
    )
    child_out = proc.stdout
    assert child_out is not None
    lines: list[str] = []

    def report_until(done: str, timeout_s: float) -> None:
        """Send the board's STATUS every 20 ms until the child printed ``done``."""
        end = time.monotonic() + timeout_s
        while done not in lines and time.monotonic() < end:
            os.write(master, park_status())
            if select.select([child_out], [], [], 0.02)[0]:
                lines.append(child_out.readline().strip())
        assert done in lines, lines

    try:
        report_until("UP", 60.0)
        report_until("STEPPED", 10.0)
        marker = b"the last frames"
        os.write(master, park_status() + marker)
        end = time.monotonic() + interval_s + 0.4
        while time.monotonic() < end:
            os.write(master, park_status())
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        stop_process(proc)
        os.close(master)
        os.close(slave)
    board = tmp_path / "rec.board"
    assert marker in board.read_bytes()
    records = list(iter_board_log(board, markers=True))
    stamps = [r.time_us for r in records]
    assert stamps == sorted(stamps)  # the times keep the monotonic clock
    assert stamps[-1] > (time.time() - 60.0) * 1e6
    steps = [wall_step_us(r.data) for r in records if r.direction == WALL_STEP]
    assert len(steps) == 1 and abs(steps[0] + 3_600_000_000) < 50_000  # the step is said


def test_a_record_exactly_one_interval_old_is_flushed(tmp_path: Path):
    """1000.01 - 1000.0 < 0.01 in floats, though 1000.0 + 0.01 == 1000.01: the flush is due."""
    clock = SteppedClock(1000.0)
    rec = recorder(tmp_path / "run", flush_interval_s=0.01, clock=clock)
    rec.board(1_700_000_000.0, TO_BOARD, b"frame")  # the first record flushes at once
    rec.board(1_700_000_000.0, TO_BOARD, b"frame")
    clock.now += 0.01
    rec.flush_if_due()
    assert on_disk(tmp_path / "run.board") == 2 * (11 + 5)
    rec.close()
