"""Recording: .tlog readable by pymavlink's own log reader, .board records round-trip."""

from pathlib import Path

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from payload_ctrl.app.recording import FROM_BOARD, TO_BOARD, Recorder, read_board_log, read_tlog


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
