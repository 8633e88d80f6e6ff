"""Replay across what a companion computer's process lives through: a wall clock that steps, a
loop that stalls, runs of the process killed or stopped and started again on the same recording.
Each recording is made by the process itself (``sitl_scripts.sim_flight``, simulated time) and
must replay with the same decisions, the event said in the notes and counted in ``seen``."""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest

from payload_ctrl.app.divergence import Decision
from payload_ctrl.app.players import BoardPlayer, MavlinkPlayer
from payload_ctrl.app.ports import Endpoints
from payload_ctrl.app.process import PayloadProcess
from payload_ctrl.app.recording import (
    LOOP_PASS,
    MARKERS,
    RUN_START,
    find_runs,
    iter_board_log,
    read_tlog,
)
from payload_ctrl.app.replay import ReplayOptions, replay
from payload_ctrl.app.replay_result import ReplayListener
from payload_ctrl.cli import main
from payload_ctrl.config import default_config, load_config_text
from sitl_scripts.sim_flight import START_UNIX_S, record_flight
from tests.settings import recorder

FLIGHT_S = 12.0
MOVE_PERIOD_S = 4.0
"""Moves at 2 s, 6 s and 10 s (a grab, a release, a grab)."""


def _flight(stem: Path, **run: object) -> Path:
    return record_flight(stem, FLIGHT_S, move_period_s=MOVE_PERIOD_S, **run)  # type: ignore[arg-type]


def _same(stem: Path) -> dict[str, int]:
    """Replay ``stem``; it must decide as recorded (and decide something); returns ``seen``."""
    result = replay(stem, default_config())
    assert result.same, (result.first_divergence, result.notes)
    assert result.board["matched"] == result.board["recorded"] >= 6
    assert result.answers["matched"] == result.answers["recorded"] >= 3
    return result.seen


class _Commands(ReplayListener):
    """The board commands' keys of both sides, in order."""

    def __init__(self) -> None:
        self.keys: dict[str, list[object]] = {"recorded": [], "reproduced": []}

    def board_command(self, side: str, decision: Decision) -> None:
        self.keys[side].append(decision.key)


def test_a_flight_on_a_loaded_computer_replays_bit_for_bit(tmp_path: Path):
    """A loaded computer runs the loop's passes late and preempts them between taking ``now``
    and writing a record. Before: the records carried the wall clock at the write, the replay
    woke on its own timers, and a level-frame goal followed the attitude predicted to another
    time: 6 differences, the first ARM_COMMAND seq 0 goals [515, 663, 716] recorded against
    [517, 663, 716] (as the demo recorded under two busy loops: [555, 707, 642] against
    [553, 707, 642])."""
    rng = random.Random(3)
    stem = record_flight(
        tmp_path / "loaded",
        40.0,
        move_period_s=MOVE_PERIOD_S,
        wall=lambda now: now + rng.uniform(0.0, 0.03),  # the write comes up to 30 ms later
        late_s=0.02,
    )
    heard = _Commands()
    result = replay(stem, default_config(), ReplayOptions(listeners=[heard]))
    assert result.same, result.first_divergence
    assert heard.keys["recorded"] == heard.keys["reproduced"]  # goals and speeds to the tick
    assert len(heard.keys["recorded"]) >= 12


@pytest.mark.parametrize("step_s", [-3600.0, 3600.0], ids=["back", "forward"])
def test_a_wall_clock_step_mid_flight_is_said_and_the_flight_replays_the_same(
    tmp_path: Path, step_s: float
):
    """Before: the records carried the wall clock, so a step back an hour mid-move made the
    replay refuse the flight's own .board ("foreign: ... not within the .tlog's (13:40:47 UTC to
    12:40:58 UTC)", first..last taken as the span), and a step forward replayed an hour of
    silence: "board status lost", 5 differences."""
    stepped_at = START_UNIX_S + 6.3  # mid-move

    def wall(now: float) -> float:
        return now + (step_s if now >= stepped_at else 0.0)

    stem = _flight(tmp_path / "stepped", wall=wall)
    seen = _same(stem)
    assert seen["wall_steps"] == 1
    result = replay(stem, default_config())
    side = "back" if step_s < 0 else "forward"
    assert any(f"the wall clock stepped {side} 3600.000 s at 6.3" in n for n in result.notes)
    assert result.duration_s < FLIGHT_S + 1.0  # the times kept the monotonic clock


def test_stalls_of_the_loop_are_replayed_as_stalls(tmp_path: Path):
    """Before: the replay ticked through the second in which the real loop did not run (SIGSTOP
    1 s idle, then 1 s mid-move): the move ended ACCEPTED on the flight, the replay said
    "board status lost" (2 differences)."""
    stem = _flight(tmp_path / "stalled", stalls=((4.5, 1.0), (6.3, 1.0)))
    assert _same(stem)["stalls"] == 2
    notes = replay(stem, default_config()).notes
    assert sum("the loop did not run for 1.0" in n for n in notes) == 2, notes


@pytest.mark.parametrize("killed", [True, False], ids=["killed", "stopped"])
def test_runs_in_one_recording_are_replayed_each_on_its_own(
    tmp_path: Path, killed: bool, capsys: pytest.CaptureFixture[str]
):
    """Before: a recording of two runs of the process (a SIGKILL and a restart on the same
    --log, or two boots into the deploy kit's one file pair) replayed as one: the second run's
    commands took the first one's seqs, 12 differences, and nothing said there were two."""
    stem = tmp_path / "two"
    record_flight(stem, 9.0, move_period_s=MOVE_PERIOD_S, killed=killed)
    record_flight(stem, 9.0, move_period_s=MOVE_PERIOD_S, append=True, start_s=START_UNIX_S + 12.0)
    runs = find_runs(stem.with_suffix(".tlog"), stem.with_suffix(".board"))
    assert [r.ended for r in runs] == [not killed, True]
    assert runs[0].tlog_stop is not None and runs[1].tlog_start == runs[0].tlog_stop > 0
    seen = _same(stem)
    assert seen["runs"] == 2 and seen["cut_short"] == int(killed)
    result = replay(stem, default_config())
    assert [r["run"] for r in result.runs] == [1, 2]
    assert all(r["divergences"] == 0 and r["format"] == 2 for r in result.runs)
    assert any(n.startswith("run 2 of 2: 9.0 s from") for n in result.notes), result.notes
    assert any("did not stop cleanly" in n for n in result.notes) is killed
    assert main(["replay", str(stem)]) == 0
    held = "2 runs, 1 cut short" if killed else "2 runs"
    assert f"the recording held: {held}\n" in capsys.readouterr().out


def test_a_changed_work_region_still_differs_with_its_reason_in_any_run(tmp_path: Path):
    """The exact replay still tells a what-if apart: a narrower region refuses the moves."""
    stem = _flight(tmp_path / "flight", stalls=((4.5, 1.0),))
    narrow = load_config_text(
        "[region]\nallowed = [{name = 'low', lo = [-0.13, -0.13, 0.0], hi = [0.13, 0.13, 0.23]}]\n"
    )
    result = replay(stem, narrow)
    assert not result.same
    d = result.first_divergence
    assert d is not None and d["reproduced_outcome"] == "refused (WORK_REGION)", d
    assert "region" in d["reason"]


def test_a_recording_of_format_1_still_replays_and_says_what_it_cannot_promise(tmp_path: Path):
    """A recording made before the passes were kept (no markers): replayed as the loop would run
    on an idle machine, within a servo tick."""
    stem = _flight(tmp_path / "new")
    old = tmp_path / "old"
    (old.with_suffix(".tlog")).write_bytes(stem.with_suffix(".tlog").read_bytes())
    rec = recorder(old)
    for r in iter_board_log(stem.with_suffix(".board"), markers=True):
        if r.direction not in MARKERS:
            rec.board(r.time_us / 1e6, r.direction, r.data)
    rec.close()
    assert [r.format for r in find_runs(old.with_suffix(".tlog"), old.with_suffix(".board"))] == [1]
    seen = _same(old)
    assert seen["format_1_runs"] == 1
    assert any("format 1" in n for n in replay(old, default_config()).notes)


def test_a_pass_that_handled_something_is_in_the_recording(tmp_path: Path):
    """The 10 Hz status snapshot writes nothing itself (the status goes out at 4 Hz here): its
    passes leave a LOOP_PASS marker; a pass with a record of its own needs none."""
    now = [START_UNIX_S]
    stem = tmp_path / "rec"
    process = PayloadProcess(
        load_config_text("[mavlink]\nstatus_hz = 4\n"),
        None,
        Endpoints("sim", "sim", stem),
        clock=lambda: now[0],
        wall=lambda: now[0],
        transport=MavlinkPlayer(iter(())),
        board=BoardPlayer(iter(())),
    )
    for _ in range(6):
        process.step(now[0])
        now[0] += 0.1
    process.close()
    records = list(iter_board_log(stem.with_suffix(".board"), markers=True))
    written = {t for t, _ in read_tlog(stem.with_suffix(".tlog"))}
    passes = [round(r.time_us / 1e5) - 17_000_000_000 for r in records if r.direction == LOOP_PASS]
    assert [r.direction for r in records[:1]] == [RUN_START]
    assert passes == [1, 2, 4]  # 0.0, 0.3 and 0.5: the status and heartbeat were written
    assert all(r.time_us not in written for r in records if r.direction == LOOP_PASS)


def test_the_fleet_table_says_per_flight_what_its_recording_held(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
):
    fleet = tmp_path / "fleet"
    _flight(fleet / "plain")
    _flight(fleet / "stalled", stalls=((4.5, 1.0),))
    _flight(fleet / "stepped", wall=lambda now: now - (3600.0 if now > START_UNIX_S + 5 else 0))
    record_flight(fleet / "restarted", 6.0, move_period_s=MOVE_PERIOD_S, killed=True)
    record_flight(
        fleet / "restarted", 6.0, move_period_s=MOVE_PERIOD_S, append=True, start_s=START_UNIX_S + 9
    )
    assert main(["replay", str(fleet), "--jobs", "2", "--json"]) == 0
    rows = {
        Path(r["flight"]).name: r for r in map(json.loads, capsys.readouterr().out.split("\n")[:-1])
    }
    assert {name: row["verdict"] for name, row in rows.items()} == dict.fromkeys(rows, "same")
    assert rows["plain"]["seen"] == ""
    assert rows["stalled"]["seen"] == "1 stall"
    assert rows["stepped"]["seen"] == "1 wall clock step"
    assert rows["restarted"]["seen"] == "2 runs, 1 cut short"
