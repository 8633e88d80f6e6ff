"""Recording: .tlog readable by pymavlink's own log reader, .board records round-trip."""

from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from payload_ctrl.app.recording import (
    FROM_BOARD,
    TO_BOARD,
    Recorder,
    read_board_log,
    read_tlog,
    split_mavlink,
)


def packets() -> list[bytes]:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    return [
        mavlink2.MAVLink_attitude_message(k * 10, 0.01 * k, 0.0, 0.0, 0.0, 0.0, 0.0).pack(mav)
        for k in range(5)
    ]


def test_tlog_is_read_by_pymavlink_with_its_timestamps(tmp_path: Path):
    rec = Recorder(tmp_path / "run")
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
    rec = Recorder(tmp_path / "run")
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


def test_data_reaches_the_file_within_the_flush_interval(tmp_path: Path):
    rec = Recorder(tmp_path / "run", flush_interval_s=1.0)
    rec.mavlink(100.0, packets()[0])  # first write flushes (nothing flushed yet)
    rec.mavlink(100.2, packets()[1])
    size_early = (tmp_path / "run.tlog").stat().st_size
    rec.mavlink(101.3, packets()[2])
    size_late = (tmp_path / "run.tlog").stat().st_size
    assert size_late > size_early
    assert size_late == sum(8 + len(p) for p in packets()[:3])
    rec.close()


def test_every_packet_the_splitter_frames_is_read_back_v1_and_unchecked_ones_too(tmp_path: Path):
    v1 = bytes([0xFE, 2, 0, 1, 1, 0, 0xAA, 0xBB, 0x12, 0x34])  # MAVLink 1 framing, CRC unchecked
    bad_crc = packets()[0][:-1] + bytes([packets()[0][-1] ^ 0xFF])
    stream = packets()[1] + b"\x00junk" + v1 + bad_crc + packets()[2]
    framed, rest, skipped = split_mavlink(stream)
    assert framed == [packets()[1], v1, bad_crc, packets()[2]]
    assert (rest, skipped) == (b"", 5)
    rec = Recorder(tmp_path / "run")
    for p in framed:
        rec.mavlink(1_700_000_000.0, p)
    rec.close()
    assert [p for _, p in read_tlog(tmp_path / "run.tlog")] == framed


@settings(max_examples=200)
@given(st.lists(st.binary(max_size=80), max_size=8))
def test_whatever_arrives_is_recorded_and_read_back_in_whole(tmp_path_factory, chunks):
    path = tmp_path_factory.mktemp("rec") / "run"
    rec = Recorder(path)
    framed: list[bytes] = []
    for chunk in chunks:  # one datagram each, as the process records them
        packets_in, _rest, _skipped = split_mavlink(chunk)
        framed += packets_in
        for p in packets_in:
            rec.mavlink(1_700_000_000.0, p)
    rec.close()
    assert [p for _, p in read_tlog(path.with_suffix(".tlog"))] == framed
