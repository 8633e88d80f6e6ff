"""Log replay: a recorded run fed back through the process gives the same board commands."""

import math
from pathlib import Path

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.process import Endpoints, PayloadProcess
from payload_ctrl.app.recording import FROM_BOARD, read_board_log
from payload_ctrl.app.replay import BoardPlayer, MavlinkPlayer, replay
from payload_ctrl.board.protocol import MagnetReport, ServoReport, StatusFlags, StatusReport, encode
from payload_ctrl.config import default_config, load_config_text

PARK_TICKS = (512, 819, 205)
MOVE = 47100


def flight() -> tuple[list[tuple[float, bytes]], list[tuple[float, StatusReport]]]:
    """Two seconds: an autopilot's heartbeat and attitude, a ground station's move at 1 s."""
    ap = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    t0 = 1_700_000_000.0
    packets = [(t0, dialect.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(ap))]
    for k in range(200):
        t = k * 0.01
        roll = math.radians(3) * math.sin(t * 3)
        msg = dialect.MAVLink_attitude_message(int(t * 1000), roll, 0.0, 0.0, 0.0, 0.0, 0.0)
        packets.append((t0 + t, msg.pack(ap)))
    move = dialect.MAVLink_command_long_message(1, 50, MOVE, 0, 12, 0, 0, 0, 0.08, 0.02, 0.24)
    packets.append((t0 + 1.0, move.pack(gcs)))
    packets.sort(key=lambda p: p[0])
    servos = (ServoReport(PARK_TICKS[0]), ServoReport(PARK_TICKS[1]), ServoReport(PARK_TICKS[2]))
    status = StatusReport(
        0xFFFF, 1, StatusFlags.NONE, MagnetReport.OFF, (False,) * 3, 120, 0, servos
    )
    reports = [(t0 + k * 0.05, status) for k in range(40)]
    return packets, reports


def record(tmp_path: Path) -> tuple[Path, list[object]]:
    """Run a live process on players of the flight, recording like the real one."""
    packets, reports = flight()
    mav = MavlinkPlayer(packets)
    board = BoardPlayer(reports)  # type: ignore[arg-type]
    stem = tmp_path / "flight"
    clock = [packets[0][0]]
    process = PayloadProcess(
        default_config(),
        None,
        Endpoints("x", "y", stem),
        clock=lambda: clock[0],
        wall=lambda: clock[0],
        transport=mav,
        board=board,
    )
    now = clock[0]
    while now < packets[-1][0] + 0.3:
        mav.now = now
        process.step(now)
        now += 0.003
        clock[0] = now
    process.close()
    return stem, [c for _, c in board.sent]


def test_a_replay_sends_the_board_what_the_recorded_run_sent(tmp_path: Path):
    stem, live = record(tmp_path)
    assert live, "the move was not taken"
    result = replay(stem, default_config())
    assert [c for _, c in result.replayed_commands] == live
    assert [c for _, c in result.recorded_commands] == live
    assert result.inputs_mavlink == 202  # our own packets are outputs, not inputs
    assert result.inputs_board == 40


def test_replay_is_deterministic_and_shows_a_changed_configuration(tmp_path: Path):
    stem, _ = record(tmp_path)
    first = replay(stem, default_config())
    second = replay(stem, default_config())
    assert first.replayed_commands == second.replayed_commands
    narrow = load_config_text(
        "[region]\nallowed = [{name = 'low', lo = [-0.13, -0.13, 0.0], hi = [0.13, 0.13, 0.23]}]\n"
    )
    changed = replay(stem, narrow)
    assert changed.replayed_commands == []  # the target is outside the narrower region


def test_the_board_log_holds_every_report_the_player_gave(tmp_path: Path):
    stem, _ = record(tmp_path)
    frames = [
        r.data for r in read_board_log(stem.with_suffix(".board")) if r.direction == FROM_BOARD
    ]
    _, reports = flight()
    assert frames == [encode(r) for _, r in reports]


def test_board_bytes_split_across_records_are_read_as_frames(tmp_path: Path):
    # The live recording stores UART chunks as read: frames may straddle two records.
    from payload_ctrl.app.recording import Recorder
    from payload_ctrl.app.replay import load_recording

    _, reports = flight()
    wire = b"".join(encode(r) for _, r in reports[:5])
    rec = Recorder(tmp_path / "split")
    for k, cut in enumerate(range(0, len(wire), 7)):  # 7-byte chunks: no frame is whole
        rec.board(1000.0 + 0.01 * k, FROM_BOARD, wire[cut : cut + 7])
    rec.close()
    (tmp_path / "split.tlog").write_bytes(b"")
    _, got, _ = load_recording(tmp_path / "split", own_compid=50)
    assert [r for _, r in got] == [r for _, r in reports[:5]]
