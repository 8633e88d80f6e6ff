"""Log replay: a recorded run fed back through the process gives the same decisions; a changed
configuration names its first differing decision and why; a log that cannot be read is an error
that says where and what, never a pass."""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.divergence import Decision, board_decision
from payload_ctrl.app.players import BoardPlayer, MavlinkPlayer, own_senders
from payload_ctrl.app.recording import (
    FROM_BOARD,
    TO_BOARD,
    BoardRecord,
    LogError,
    iter_board_log,
    read_board_log,
    to_us,
)
from payload_ctrl.app.replay import ReplayOptions, replay
from payload_ctrl.app.replay_passes import STEP_S, after_the_last_record
from payload_ctrl.app.replay_result import ReplayListener
from payload_ctrl.board.framing import encode
from payload_ctrl.board.protocol import (
    ArmCommand,
    Command,
    MagnetCommand,
    MagnetOp,
    MagnetReport,
    Ping,
    StatusBits,
)
from payload_ctrl.board.reports import ServoReport, StatusReport
from payload_ctrl.cli import main
from payload_ctrl.config import default_config, load_config_text
from sitl_scripts.sim_flight import run_recorded
from tests.app.parked import healthy_info
from tests.settings import recorder

PARK_TICKS = (512, 819, 205)
MOVE = 47100
T0 = 1_700_000_000.0


def flight() -> tuple[list[tuple[float, bytes]], list[tuple[float, StatusReport]]]:
    """Two seconds: an autopilot's heartbeat and attitude, a ground station's move at 1 s."""
    ap = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    packets = [(T0, dialect.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(ap))]
    for k in range(200):
        t = k * 0.01
        roll = math.radians(3) * math.sin(t * 3)
        msg = dialect.MAVLink_attitude_message(int(t * 1000), roll, 0.0, 0.0, 0.0, 0.0, 0.0)
        packets.append((T0 + t, msg.pack(ap)))
    move = dialect.MAVLink_command_long_message(1, 50, MOVE, 0, 12, 0, 0, 0, 0.08, 0.02, 0.24)
    packets.append((T0 + 1.0, move.pack(gcs)))
    packets.sort(key=lambda p: p[0])
    servos = (ServoReport(PARK_TICKS[0]), ServoReport(PARK_TICKS[1]), ServoReport(PARK_TICKS[2]))
    status = StatusReport(
        0xFFFF, 1, StatusBits.NONE, MagnetReport.OFF, (False,) * 3, 120, 0, servos
    )
    reports = [(T0 + k * 0.05, status) for k in range(40)]
    return packets, reports


def board_records(reports: list[tuple[float, StatusReport]]) -> Iterator[BoardRecord]:
    """The board's frames: its STATUSes, and after the first its INFO (the arm's servos)."""
    for k, (t, report) in enumerate(reports):
        yield BoardRecord(round(t * 1e6), FROM_BOARD, encode(report))
        if k == 0:
            yield BoardRecord(round(t * 1e6) + 500, FROM_BOARD, healthy_info())


def record(
    tmp_path: Path, name: str = "flight", extra: tuple[tuple[float, bytes], ...] = ()
) -> tuple[Path, list[Command]]:
    """Run a live process on players of the flight (and ``extra`` packets, (s since the start,
    packet)), recording like the real one."""
    packets, reports = flight()
    packets = sorted([*packets, *((T0 + t, p) for t, p in extra)], key=lambda p: p[0])
    mav = MavlinkPlayer(iter(packets))
    live: list[Command] = []
    board = BoardPlayer(board_records(reports), on_sent=lambda t, c: live.append(c))
    stem = run_recorded(tmp_path / name, mav, board, T0, packets[-1][0] + 0.3 - T0, step_s=0.003)
    return stem, live


class Commands(ReplayListener):
    """Every board command of both sides, in order."""

    def __init__(self) -> None:
        self.seen: dict[str, list[Decision]] = {"recorded": [], "reproduced": []}

    def board_command(self, side: str, decision: Decision) -> None:
        self.seen[side].append(decision)


def test_a_replay_makes_the_recorded_decisions_and_reads_direction_from_the_recording(
    tmp_path: Path,
):
    stem, live = record(tmp_path)
    assert live, "the move was not taken"
    heard = Commands()
    result = replay(stem, default_config(), ReplayOptions(listeners=[heard]))
    assert result.same and result.first_divergence is None
    assert [d.seq for d in heard.seen["reproduced"]] == [c.seq for c in live]  # type: ignore[union-attr]
    assert [d.key for d in heard.seen["reproduced"]] == [d.key for d in heard.seen["recorded"]]
    assert result.mavlink_inputs == 202  # the arm's own packets are outputs, not inputs
    assert result.own_ids == [(1, 50)]
    assert result.board_reports == 41  # 40 STATUS and one INFO
    # the board never reports the move taken: the core re-sends it (same seq), and so does the
    # replay, at the same moments
    assert result.board["recorded_resends"] == result.board["reproduced_resends"] == 3
    assert result.answers["recorded"] == result.answers["matched"]


def test_a_changed_configuration_names_the_first_difference_and_its_reason(tmp_path: Path):
    stem, _ = record(tmp_path)
    first = replay(stem, default_config())
    assert replay(stem, default_config()).summary() == first.summary()  # deterministic
    narrow = load_config_text(
        "[region]\nallowed = [{name = 'low', lo = [-0.13, -0.13, 0.0], hi = [0.13, 0.13, 0.23]}]\n"
    )
    changed = replay(stem, narrow)
    assert not changed.same and changed.board["reproduced"] == 0
    d = changed.first_divergence
    assert d is not None
    assert d["stream"] == "board commands" and d["kind"] == "missing"
    assert d["recorded"].startswith("ARM_COMMAND seq 0: goals")
    assert d["reproduced"] is None
    # the live loop took the move at its first pass after 1 s (3 ms passes)
    assert d["cause"].startswith(
        "move to body (0.080, 0.020, 0.240) m, magnet KEEP from 255/190 at 1.00"
    )
    assert d["recorded_answer"] == "IN_PROGRESS" or d["recorded_answer"] == "ACCEPTED"
    assert d["reproduced_outcome"] == "refused (WORK_REGION)"
    assert "allowed region" in d["reason"] or "work region" in d["reason"], d["reason"]
    assert 0.99 <= d["time_s"] <= 1.01


def test_another_compid_in_the_configuration_does_not_feed_the_arms_packets_back_in(
    tmp_path: Path,
):
    stem, _ = record(tmp_path)
    other = load_config_text("[mavlink]\ncompid = 60\n")
    result = replay(stem, other)
    assert result.mavlink_inputs == 202
    assert result.own_packets == replay(stem, default_config()).own_packets > 0
    assert any("compid 60" in note for note in result.notes)
    assert result.board["reproduced"] == 0  # the move was addressed to compid 50


def test_the_arm_is_found_by_its_heartbeat_whatever_its_ids(tmp_path: Path):
    arm = dialect.MAVLink(None, srcSystem=7, srcComponent=77)
    other = dialect.MAVLink(None, srcSystem=7, srcComponent=1)
    hb_arm = dialect.MAVLink_heartbeat_message(48, 8, 0, 0, 4, 3).pack(arm)
    hb_ap = dialect.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(other)
    assert own_senders([(0, hb_ap), (0, hb_arm)]) == {(7, 77)}
    assert own_senders([(0, hb_ap), (0, hb_arm)], compid=77) == {(7, 77)}


def _arm_status(sender: dialect.MAVLink) -> bytes:
    nan3 = [math.nan] * 3
    return bytes(
        dialect.MAVLink_payload_arm_status_message(
            0, 1, 0, 0, nan3, nan3, nan3, math.nan, 0, 0, 0, 0, 0, 0, 0, 0
        ).pack(sender)
    )


def test_a_spoofed_arm_status_is_an_input_and_is_reported_not_taken_for_the_arm(
    tmp_path: Path,
):
    """Before: any sender of PAYLOAD_ARM_STATUS was the arm, so one datagram (even with a bad
    CRC) claiming the ground station's ids made the station's commands outputs: 13 differences,
    the first "missing ARM_COMMAND seq 0"."""
    gcs = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    spoof = bytearray(_arm_status(gcs))
    spoof[-1] ^= 0xFF  # a bad CRC: the live process dropped it
    valid_claim = dialect.MAVLink(None, srcSystem=9, srcComponent=50)
    beat = dialect.MAVLink_heartbeat_message(48, 8, 0, 0, 4, 3).pack(valid_claim)
    stem, live = record(tmp_path, extra=((0.5, bytes(spoof)), (0.6, bytes(_arm_status(gcs)))))
    assert live, "the move was not taken"
    result = replay(stem, default_config())
    assert result.same, result.first_divergence
    assert result.own_ids == [(1, 50)]
    assert result.mavlink_inputs == 204  # the two claims are inputs, as they were live
    assert any("255/190 claimed to be the arm (2 " in note for note in result.notes), result.notes
    # a CRC-valid HEARTBEAT of the arm's kind from another sysid with the arm's compid: both
    # send as the arm at once, and that is said
    stem2, _ = record(tmp_path, "two", extra=tuple((0.1 * k, bytes(beat)) for k in range(1, 15)))
    twice = replay(stem2, default_config())
    assert any("9/50" in note and "1/50" in note for note in twice.notes), twice.notes


def test_board_bytes_split_across_records_are_read_as_frames(tmp_path: Path):
    # The live recording stores UART chunks as read: frames may straddle two records.
    _, reports = flight()
    wire = b"".join(encode(r) for _, r in reports[:5])
    rec = recorder(tmp_path / "split")
    for k, cut in enumerate(range(0, len(wire), 7)):  # 7-byte chunks: no frame is whole
        rec.board(T0 + 0.01 * k, FROM_BOARD, wire[cut : cut + 7])
    rec.close()
    player = BoardPlayer(iter_board_log(tmp_path / "split.board"))
    assert player.poll(math.inf) == [r for _, r in reports[:5]]


def test_the_board_log_holds_every_report_the_player_gave(tmp_path: Path):
    stem, _ = record(tmp_path)
    frames = [
        r.data for r in read_board_log(stem.with_suffix(".board")) if r.direction == FROM_BOARD
    ]
    _, reports = flight()
    assert frames == [r.data for r in board_records(reports)]


def _append_to_board(stem: Path, t: float, *commands: Command) -> None:
    rec = recorder(stem)
    for c in commands:
        rec.board(t, TO_BOARD, encode(c))
    rec.close()


def test_pings_are_counted_not_compared_and_a_recorded_resend_is_named(tmp_path: Path):
    stem, live = record(tmp_path)
    _append_to_board(stem, T0 + 0.5, Ping())  # the link's own, after a port open
    with_ping = replay(stem, default_config())
    assert with_ping.same and with_ping.board["recorded_pings"] == 1
    first = live[0]
    assert isinstance(first, ArmCommand)
    _append_to_board(stem, T0 + 1.9, first)  # the same seq once more than the core re-sent it
    resent = replay(stem, default_config())
    assert resent.board["recorded_resends"] == with_ping.board["recorded_resends"] + 1
    assert resent.board["reproduced_resends"] == with_ping.board["reproduced_resends"]
    d = resent.first_divergence
    assert d is not None and d["kind"] == "missing" and "(re-sent)" in d["recorded"]


def test_the_board_player_takes_the_same_seq_more_than_once():
    sent: list[Command] = []
    player = BoardPlayer(iter(()), on_sent=lambda t, c: sent.append(c))
    command = MagnetCommand(3, MagnetOp.GRAB)
    assert player.send(command, 1.0) and player.send(command, 1.2)
    assert sent == [command, command]


# ---------------------------------------------------------------- logs that cannot be read


def _damage(stem: Path, case: str) -> Path:
    """Damage one file of a good recording as ``case`` says; returns the damaged file."""
    tlog, board = stem.with_suffix(".tlog"), stem.with_suffix(".board")
    rng = __import__("random").Random(7)
    if case == "empty board":
        board.write_bytes(b"")
        return board
    if case == "empty tlog":
        tlog.write_bytes(b"")
        return tlog
    if case == "random board":
        board.write_bytes(bytes(rng.randrange(256) for _ in range(4000)))
        return board
    if case == "random tlog":
        tlog.write_bytes(bytes(rng.randrange(256) for _ in range(4000)))
        return tlog
    if case == "truncated tlog":
        tlog.write_bytes(tlog.read_bytes()[:-5])
        return tlog
    if case == "truncated board":
        board.write_bytes(board.read_bytes()[:-3])
        return board
    if case == "damaged tlog":
        data = bytearray(tlog.read_bytes())
        data[len(data) // 2 : len(data) // 2 + 40] = bytes(40)
        tlog.write_bytes(bytes(data))
        return tlog
    if case == "damaged board":
        data = bytearray(board.read_bytes())
        data[len(data) // 2 : len(data) // 2 + 40] = b"\xff" * 40
        board.write_bytes(bytes(data))
        return board
    if case == "foreign board":  # plausible records, no board frames in them
        rec = recorder(stem.with_name("foreign"))
        for k in range(50):
            rec.board(T0 + k, FROM_BOARD, b"hello world, not a board frame")
        rec.close()
        os.replace(stem.with_name("foreign").with_suffix(".board"), board)
        return board
    if case == "another flight's board":  # good records, two hours later
        other = stem.with_name("later")
        rec = recorder(other)
        _, reports = flight()
        for t, report in reports:
            rec.board(t + 7200.0, FROM_BOARD, encode(report))
        rec.close()
        os.replace(other.with_suffix(".board"), board)
        return board
    raise AssertionError(case)


CASES = {
    "empty board": "empty",
    "empty tlog": "empty",
    "random board": "not a .board file",
    "random tlog": "not a .tlog file",
    "truncated tlog": "truncated",
    "truncated board": "truncated",
    "damaged tlog": "damaged",
    "damaged board": "damaged",
    "foreign board": "foreign",
    "another flight's board": "not the same flight",
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_each_damaged_log_is_an_error_naming_the_file_and_what(tmp_path: Path, case: str, capsys):
    stem, _ = record(tmp_path)
    path = _damage(stem, case)
    with pytest.raises(LogError) as err:
        replay(stem, default_config())
    assert str(path) in str(err.value) and CASES[case] in str(err.value), str(err.value)
    if case not in ("empty board", "empty tlog", "foreign board", "another flight's board"):
        assert " at byte " in str(err.value)
    assert main(["replay", str(stem)]) == 2
    assert CASES[case] in capsys.readouterr().err


def test_a_truncated_end_can_be_replayed_on_request(tmp_path: Path, capsys):
    stem, _ = record(tmp_path)
    _damage(stem, "truncated tlog")
    assert main(["replay", str(stem), "--allow-truncated", "--json"]) == 0
    assert "truncated" in capsys.readouterr().out


def test_the_command_line_explains_the_first_difference(tmp_path: Path, capsys):
    stem, _ = record(tmp_path)
    conf = tmp_path / "narrow.toml"
    conf.write_text(
        "[region]\nallowed = [{name = 'low', lo = [-0.13, -0.13, 0.0], hi = [0.13, 0.13, 0.23]}]\n"
    )
    assert main(["replay", str(stem), "--config", str(conf)]) == 1
    out = capsys.readouterr().out
    assert "difference" in out and "refused (WORK_REGION)" in out and "cause" in out


def test_a_goal_a_tick_off_is_the_same_decision_two_ticks_are_not():
    from payload_ctrl.app.divergence import StreamDiff, board_decision

    def arm(goals: tuple[int, int, int], speeds: tuple[int, int, int]) -> Decision:
        return board_decision(0.0, ArmCommand(1, goals, speeds, MagnetOp.KEEP), False)

    seen: list[object] = []
    diff = StreamDiff("board commands", seen.append)
    diff.add_recorded(arm((496, 638, 795), (4, 42, 135)))
    diff.add_reproduced(arm((495, 638, 795), (4, 43, 135)))  # rounding of a level-frame goal
    diff.add_recorded(arm((500, 600, 700), (4, 42, 135)))
    diff.add_reproduced(arm((502, 600, 700), (4, 42, 135)))
    diff.finish()
    assert diff.matched == 1 and diff.divergences == 1 and len(seen) == 1


def test_arm_commands_that_differ_only_in_the_magnet_action_are_different_decisions(
    tmp_path: Path,
):
    """A replay that grabs where the flight kept (or released) must not pass: the magnet action
    is part of an arm command, however close its goals are."""
    from payload_ctrl.app.divergence import same

    def arm(magnet: MagnetOp, goal: int = 496) -> Decision:
        return board_decision(0.0, ArmCommand(1, (goal, 638, 795), (4, 42, 135), magnet), False)

    assert same(arm(MagnetOp.KEEP), arm(MagnetOp.KEEP, 495))
    for a in MagnetOp:
        for b in MagnetOp:
            assert same(arm(a), arm(b, 495)) is (a is b)
    # the same through a replay: the recorded flight's arm commands rewritten to grab
    stem, _ = record(tmp_path)
    board = stem.with_suffix(".board")
    records = list(read_board_log(board))
    board.unlink()
    rec = recorder(stem)
    for r in records:
        data = r.data
        if r.direction == TO_BOARD and data[2] == ArmCommand.MSG_ID:
            cmd = ArmCommand.from_payload(data[3:-1])
            data = encode(dataclasses.replace(cmd, magnet=MagnetOp.GRAB))
        rec.board(r.time_us / 1e6, r.direction, data)
    rec.close()
    result = replay(stem, default_config())
    assert not result.same
    d = result.first_divergence
    assert d is not None and d["kind"] == "changed"
    assert d["recorded"].endswith("magnet GRAB") and d["reproduced"].endswith("magnet KEEP")


def test_the_command_line_leaves_the_logging_as_it_found_it(tmp_path: Path):
    import logging

    stem, _ = record(tmp_path)
    logger = logging.getLogger("payload_ctrl")
    before = logger.level
    assert main(["replay", str(stem), "--quiet"]) == 0
    assert logger.level == before


@settings(max_examples=300, deadline=None)
@given(st.integers(min_value=1_600_000_000_000_000, max_value=2_100_000_000_000_000))
def test_a_run_on_the_emulated_board_ends_one_step_after_its_last_record(last_us: int):
    # The clock is kept in whole us (a pass at ``to_us(now) / 1e6``). In Unix seconds about half
    # of all end times put ``last + STEP_S`` an ulp above its own rounding: a replay on the
    # emulated board (asked for, or a recording without its .board file) once waited there for
    # ever for the clock to pass it.
    last = last_us / 1e6
    now, passes = last, 0
    while (tail := after_the_last_record(now, last)) is not None:
        now, passes = to_us(tail) / 1e6, passes + 1
        assert passes == 1, f"no end after {last!r}"
    assert to_us(now) == last_us + to_us(STEP_S)


def test_the_end_time_that_never_ended_ends():
    last = 1798087361.957431  # a recorded flight's, replayed on the emulated board
    assert to_us(last + STEP_S) / 1e6 < last + STEP_S  # the trap: the old test stayed true
    tail = after_the_last_record(last, last)
    assert tail is not None and after_the_last_record(to_us(tail) / 1e6, last) is None
