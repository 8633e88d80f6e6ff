"""Log replay: a recorded flight fed through the unchanged process, offline and in simulated time.

The players (``payload_ctrl.app.players``) stand where the live links stand: what other
systems sent (the .tlog's packets from anyone but the arm) and what the board sent (the .board
log's FROM_BOARD bytes) come back at their recorded times; what the process sends is compared,
as it comes, with what the recorded process sent (``payload_ctrl.app.divergence``). Time advances
from record to record, with the loop's timer step in between, so a replay is deterministic: the
same log and configuration give the same decisions, run after run.

Which .tlog packets were the arm's own is read from the recording: the senders of CRC-valid
HEARTBEATs of the arm's kind (MAV_TYPE_GRIPPER, MAV_AUTOPILOT_INVALID) with the configured compid
(or, when none has it, the compid of the sender of most of them, with a note). Anyone else who
sent PAYLOAD_ARM_STATUS or the arm's HEARTBEAT is reported, and its packets stay inputs. Both
files are read in chunks and the comparison holds only what is not yet lined up, so memory stays
flat in the log's length. A damaged, truncated, empty or foreign log raises ``LogError`` (where
and what), never passes.

Without a .board file (an autopilot's own log) the board is the emulated one
(``mcu_emulator.board.BoardModel``) stepped in simulated time: what the arm would have done.
"""

from __future__ import annotations

import heapq
import math
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from payload_ctrl.app.divergence import (
    TICK_TOLERANCE,
    Divergence,
    StreamDiff,
    answer_decision,
    board_decision,
)
from payload_ctrl.app.explain import RECENT, AnswerDecoder, Explainer
from payload_ctrl.app.players import (
    BoardPlayer,
    EmulatedBoardPort,
    MavlinkPlayer,
    TimedPacket,
    TlogScan,
    scan_tlog,
    steady_board,
    steady_tlog,
)
from payload_ctrl.app.ports import Endpoints
from payload_ctrl.app.process import PayloadProcess
from payload_ctrl.app.recording import (
    LogError,
    RecordedRun,
    find_runs,
    iter_board_log,
    iter_tlog,
)
from payload_ctrl.app.replay_checks import (
    check_content,
    check_same_flight,
    claim_notes,
    utc,
    vars_of,
)
from payload_ctrl.app.replay_passes import ObservedController, RunPasses
from payload_ctrl.app.replay_result import ReplayListener, ReplayResult
from payload_ctrl.board.protocol import Command, Request
from payload_ctrl.config import Config
from payload_ctrl.core.events import InputEvent, OutputEvent
from payload_ctrl.mavlink.ids import MavResult


@dataclass
class ReplayOptions:
    """How to replay: ``on_truncated`` takes a truncated log end instead of an error;
    ``extra_inputs`` (time-ordered (Unix s, packet)) are merged into the MAVLink inputs (a
    targets file); ``on_progress(bytes_read, bytes_total)`` is told now and then; ``listeners``
    hear the replay as it runs."""

    on_truncated: Callable[[LogError], None] | None = None
    extra_inputs: Iterable[TimedPacket] = ()
    on_progress: Callable[[int, int], None] | None = None
    listeners: list[ReplayListener] = field(default_factory=list)
    emulate_board: bool = False
    """Close the loop with the emulated board even when there is a .board file: the arm moves
    as the replayed decisions would have moved it (with the recorded board it moves as it did
    on the flight, whatever the replay decides); nothing is compared then."""


def _timed(records: Iterable[tuple[int, bytes]], offset_us: int) -> Iterator[TimedPacket]:
    """(s on the recording process's clock, packet) of (Unix us, packet) records."""
    for time_us, packet in records:
        yield (time_us - offset_us) / 1e6, packet


def replay(stem: Path, config: Config, options: ReplayOptions | None = None) -> ReplayResult:
    """Run the recording at ``stem`` (.tlog, and .board when there is one) through a fresh
    process, each run of the recorded process on one of its own; raise ``LogError`` for a log
    that cannot be read."""
    return _Replay(stem, config, options or ReplayOptions()).result()


class _Replay:
    """One replay: the recording's runs one after another, each on a fresh process, the
    decisions of each compared with its own recorded ones; the counts and notes of them all."""

    def __init__(self, stem: Path, config: Config, opts: ReplayOptions) -> None:
        self.config = config
        self.opts = opts
        self.tlog = tlog = stem.with_suffix(".tlog")
        self.board_log = board_log = stem.with_suffix(".board")
        if not tlog.is_file():
            raise LogError(tlog, "no such file")
        self.listeners = opts.listeners
        self.notes: list[str] = []
        self.truncated: Callable[[LogError], None] | None = None
        self.cut_short = False
        if opts.on_truncated is not None:
            on_truncated = opts.on_truncated

            def note_truncated(error: LogError) -> None:
                self.notes.append(f"{error} - the records before it are replayed")
                self.cut_short = True
                on_truncated(error)

            self.truncated = note_truncated
        self.explainer = Explainer()
        self.first: list[dict[str, Any]] = []
        self.t0 = math.nan
        self.answers = AnswerDecoder()
        self.pings = {"recorded": 0, "reproduced": 0}
        self.resends = {"recorded": 0, "reproduced": 0}
        self.commands = {"recorded": 0, "reproduced": 0}
        self.finals = {"recorded": 0, "reproduced": 0}
        self.sent = 0
        self.matched = {"board": 0, "answers": 0}
        self.divergences = 0
        self.runs: list[dict[str, Any]] = []
        self.own: set[tuple[int, int]] = set()
        self.emulated = False
        self.inputs = self.own_packets = self.board_reports = self.internal_errors = 0
        self.unreadable = 0
        self.board_drops: dict[str, int] = {}
        self.mavlink_drops: dict[str, int] = {}
        self.start_unix_s = math.nan
        self.end_s = math.nan
        # the run being replayed
        self.cut_s = math.inf
        self.uncompared = 0
        self.seen_seqs: dict[str, deque[int]] = {}
        self.board_diff = StreamDiff("board commands", self._on_divergence)
        self.answer_diff = StreamDiff("command answers", self._on_divergence)
        self.run_emulated = False
        self.clock = [math.nan]
        self.tlog_base = 0
        """The replayed process's clock (and wall clock): the pass's time."""
        board = board_log if board_log.is_file() else None
        next(iter_tlog(tlog, on_truncated=lambda e: None), None)  # the .tlog's errors come first
        self.spans = find_runs(tlog, board, self.truncated)
        extra = list(opts.extra_inputs)
        for k, span in enumerate(self.spans):
            later = self.spans[k + 1].first_us if k + 1 < len(self.spans) else None
            mine = [p for p in extra if later is None or p[0] * 1e6 < later]
            extra = extra[len(mine) :]
            self._replay_run(k, span, mine)
        if opts.on_progress is not None:
            total = tlog.stat().st_size
            opts.on_progress(total, total)

    # ------------------------------------------------------------------ decisions

    def _on_divergence(self, d: Divergence) -> None:
        if self.first and not self.listeners:
            return  # only the first is explained in the summary
        explained = self.explainer.explain(d, self.t0)
        if len(self.spans) > 1:
            explained["run"] = len(self.runs) + 1
        if not self.first:
            self.first.append(explained)
        for listener in self.listeners:
            listener.divergence(d, explained)

    def _compared(self, t: float) -> bool:
        """Whether a decision at ``t`` is compared (not after the run's cut); counts it if not."""
        if t <= self.cut_s:
            return True
        self.uncompared += 1
        return False

    def _command(self, side: str, t: float, cmd: Command) -> None:
        if isinstance(cmd, Request):
            self.pings[side] += 1  # PING / INFO_REQUEST, link level: not a decision of the core
            return
        if not self._compared(t):
            return
        self.commands[side] += 1
        seqs = self.seen_seqs[side]
        again = cmd.seq in seqs
        if again:
            self.resends[side] += 1
        else:
            seqs.append(cmd.seq)
        decision = board_decision(t, cmd, again)
        for listener in self.listeners:
            listener.board_command(side, decision)
        if not self.run_emulated:
            diff = self.board_diff
            (diff.add_recorded if side == "recorded" else diff.add_reproduced)(decision)

    def _answer(self, side: str, t: float, packet: bytes) -> None:
        if side == "reproduced":
            self.sent += 1
        msg = self.answers.decode(packet)
        if msg is None:
            return
        explainer = self.explainer
        if msg.get_type() == "STATUSTEXT":
            if side == "recorded":
                explainer.recorded_texts.append((t, str(msg.text)))
            return
        if side == "recorded":
            explainer.recorded_answers.append(
                (
                    t,
                    msg.command,
                    msg.result,
                    msg.result_param2,
                    msg.target_system,
                    msg.target_component,
                )
            )
        if msg.result == MavResult.IN_PROGRESS or not self._compared(t):
            return
        self.finals[side] += 1
        decision = answer_decision(t, msg.command, msg.result, msg.result_param2)
        for listener in self.listeners:
            listener.answer(side, decision, msg.result, msg.result_param2)
        if self.run_emulated:
            return  # nothing recorded to compare with
        diff = self.answer_diff
        (diff.add_recorded if side == "recorded" else diff.add_reproduced)(decision)

    # ------------------------------------------------------------------ one run

    def _replay_run(self, k: int, span: RecordedRun, extra: list[TimedPacket]) -> None:
        """Replay the run ``span`` (the ``k``-th) on a fresh process."""
        opts, config, listeners = self.opts, self.config, self.listeners
        tlog, board_log = self.tlog, self.board_log
        emulated = opts.emulate_board or not board_log.is_file() or span.board_stop == 0
        self.run_emulated = emulated
        self.emulated = emulated if not self.runs else self.emulated and emulated
        compid = span.info.get("compid")
        scan = scan_tlog(
            iter_tlog(
                tlog, on_truncated=lambda e: None, start=span.tlog_start, stop=span.tlog_stop
            ),
            compid if isinstance(compid, int) else config.mavlink.compid,
        )
        own = scan.own
        self.own |= own
        offset = span.offset_us
        steady = span.format == 1
        tlog_records = iter_tlog(
            tlog, on_truncated=self.truncated, start=span.tlog_start, stop=span.tlog_stop
        )
        packets: Iterator[TimedPacket] = _timed(
            steady_tlog(tlog_records) if steady else tlog_records, offset
        )
        if extra:
            packets = heapq.merge(packets, iter(extra), key=lambda p: p[0])
        self.seen_seqs = {"recorded": deque(maxlen=RECENT), "reproduced": deque(maxlen=RECENT)}
        tolerance = 0 if span.format >= 2 else TICK_TOLERANCE
        self.board_diff = StreamDiff("board commands", self._on_divergence, tolerance=tolerance)
        self.answer_diff = StreamDiff("command answers", self._on_divergence)
        self.uncompared = 0
        self.tlog_base = span.tlog_start
        mav = MavlinkPlayer(
            packets,
            own,
            on_own=lambda t, p: self._answer("recorded", t, p),
            on_sent=lambda t, p: self._answer("reproduced", t, p),
        )
        board: BoardPlayer | EmulatedBoardPort
        if emulated:
            board = EmulatedBoardPort(on_sent=lambda t, c: self._command("reproduced", t, c))
            why = "asked for" if board_log.is_file() and span.board_stop != 0 else "no .board file"
            if why not in " ".join(self.notes):
                self.notes.append(
                    f"{why}: the board is the emulated one (what the arm would have done)"
                )
            start = mav.next_time
        else:
            records = iter_board_log(
                board_log,
                on_truncated=self.truncated,
                markers=True,
                start=span.board_start,
                stop=span.board_stop,
            )
            board = BoardPlayer(
                steady_board(records) if steady else records,
                on_recorded=lambda t, c: self._command("recorded", t, c),
                on_sent=lambda t, c: self._command("reproduced", t, c),
                offset_us=offset,
            )
            start = min(mav.next_time, board.next_pass_time(-math.inf))
            check_same_flight(board_log, board, scan)
        exact = span.format >= 2 and not emulated
        if math.isnan(self.t0):
            self.t0 = start
            self.start_unix_s = start + offset / 1e6
        self.cut_s = math.inf
        if not emulated and not (span.ended and not self.cut_short) and span.last_us is not None:
            tlog_last = round(scan.last_s * 1e6) if not math.isnan(scan.last_s) else span.last_us
            self.cut_s = (min(tlog_last, span.last_us) - offset) / 1e6
        if scan.compid is not None and scan.compid != config.mavlink.compid:
            note = (
                f"the configuration's compid {config.mavlink.compid} is not the recording's "
                f"({scan.compid}): commands addressed to the recorded arm are not for this one"
            )
            if note not in self.notes:
                self.notes.append(note)
        for note in claim_notes(scan):
            if note not in self.notes:
                self.notes.append(note)
        clock = self.clock = [start]
        process = PayloadProcess(
            config,
            None,
            Endpoints("replay", "replay"),
            clock=lambda: clock[0],
            wall=lambda: clock[0],
            transport=mav,
            board=board,
        )
        explainer = self.explainer

        def hear(now: float, event: InputEvent, outputs: list[OutputEvent]) -> None:
            explainer.core_step(now, event, outputs)
            for listener in listeners:
                listener.core_step(now, event, outputs)

        process.core = ObservedController(process.core, hear)
        stalls: list[tuple[float, float]] = []
        passes = RunPasses(
            listeners, opts.on_progress, tlog.stat().st_size, self.tlog_base, self.clock, self.cut_s
        )
        if exact:
            assert isinstance(board, BoardPlayer)
            now = passes.recorded(process, mav, board, start, stalls)
        else:
            now = passes.computed(process, mav, board, start, stalls)
        process.close()
        if isinstance(board, BoardPlayer):
            board.finish()
        self.board_diff.finish()
        self.answer_diff.finish()
        check_content(tlog, board_log, mav, board, process)
        self._tally(k, span, scan, mav, board, process, start, now, stalls)

    def _tally(
        self,
        k: int,
        span: RecordedRun,
        scan: TlogScan,
        mav: MavlinkPlayer,
        board: BoardPlayer | EmulatedBoardPort,
        process: PayloadProcess,
        start: float,
        end: float,
        stalls: list[tuple[float, float]],
    ) -> None:
        """Add the run's counts to the replay's, and say what it was."""
        t0 = self.t0
        divergences = self.board_diff.divergences + self.answer_diff.divergences
        self.divergences += divergences
        self.matched["board"] += self.board_diff.matched
        self.matched["answers"] += self.answer_diff.matched
        self.inputs += mav.inputs
        self.own_packets += mav.own_packets
        self.board_reports += board.reports
        self.unreadable += getattr(board, "rejected_commands", 0)
        self.internal_errors += process.internal_errors
        for key, value in vars_of(board.drops).items():
            if value:
                self.board_drops[key] = self.board_drops.get(key, 0) + value
        for key, value in process.codec.counters.by_reason.items():
            self.mavlink_drops[key] = self.mavlink_drops.get(key, 0) + value
        self.end_s = end
        offset_s = span.offset_us / 1e6
        steps = [(t / 1e6 - offset_s - t0, step / 1e6) for t, step in span.wall_steps]
        if span.format == 1:
            steps += [(t - offset_s - t0, step) for t, step in scan.jumps]
        killed = not span.ended and span.format >= 2
        run: dict[str, Any] = {
            "run": k + 1,
            "format": span.format,
            "start_unix_s": start + offset_s,
            "start_s": round(start - t0, 3),
            "duration_s": round(end - start, 3),
            "ended": "stopped" if span.ended else "killed or cut off" if killed else "unknown",
            "divergences": divergences,
            "stalls": [[round(t - t0, 3), round(gap, 3)] for t, gap in stalls],
            "wall_steps": [[round(t, 3), round(step, 3)] for t, step in steps],
            "not_compared": self.uncompared,
        }
        for key in ("pid", "boot_id"):
            if key in span.info:
                run[key] = span.info[key]
        self.runs.append(run)
        many = len(self.spans) > 1
        name = f"run {k + 1} of {len(self.spans)}" if many else "the run"
        if many:
            self.notes.append(
                f"{name}: {end - start:.1f} s from {utc(start + offset_s)}"
                + (f" (pid {span.info['pid']})" if "pid" in span.info else "")
                + f", {divergences} differences"
            )
        if span.format == 1 and not self.run_emulated:
            self.notes.append(
                f"{name} was recorded before the loop's passes were kept (format 1): the replay"
                " wakes as the loop would on an idle machine; decisions timed by a loaded or"
                " stalled loop can differ"
            )
        if killed and math.isfinite(self.cut_s):
            self.notes.append(
                f"{name} did not stop cleanly (killed, or a power loss): what it decided after"
                f" {self.cut_s - t0:.3f} s, where one of its files ends, is not compared"
                f" ({self.uncompared} decisions)"
            )
        elif self.uncompared:
            self.notes.append(
                f"{name}: {self.uncompared} decisions after {self.cut_s - t0:.3f} s, where one of"
                " its files ends, are not compared"
            )
        for t, gap in stalls:
            self.notes.append(
                f"{name}: the loop did not run for {gap:.3f} s from {t - t0:.3f} s (a stall);"
                " the replay made no pass in it either"
            )
        for t, step in steps:
            self.notes.append(
                f"{name}: the wall clock stepped {'back' if step < 0 else 'forward'}"
                f" {abs(step):.3f} s at {t:.3f} s"
                + (
                    "; the recording's times went on with the monotonic clock"
                    if span.format >= 2
                    else "; taken out of the record times (format 1: what passed across it is"
                    " not known)"
                )
            )

    def result(self) -> ReplayResult:
        seen = {
            "runs": len(self.runs),
            "format_1_runs": sum(1 for r in self.runs if r["format"] == 1),
            "cut_short": sum(1 for r in self.runs if r["ended"] == "killed or cut off"),
            "stalls": sum(len(r["stalls"]) for r in self.runs),
            "wall_steps": sum(len(r["wall_steps"]) for r in self.runs),
            "arm_claims": sum(1 for note in self.notes if " claimed to be the arm " in note),
        }
        return ReplayResult(
            start_unix_s=self.start_unix_s,
            duration_s=self.end_s - self.t0,
            mavlink_inputs=self.inputs,
            own_packets=self.own_packets,
            own_ids=sorted(self.own),
            board_reports=self.board_reports,
            board={
                "recorded": self.commands["recorded"],
                "reproduced": self.commands["reproduced"],
                "matched": self.matched["board"],
                "recorded_resends": self.resends["recorded"],
                "reproduced_resends": self.resends["reproduced"],
                "recorded_pings": self.pings["recorded"],
                "recorded_unreadable": self.unreadable,
            },
            answers={
                "recorded": self.finals["recorded"],
                "reproduced": self.finals["reproduced"],
                "matched": self.matched["answers"],
            },
            divergences=self.divergences,
            first_divergence=self.first[0] if self.first else None,
            emulated_board=self.emulated,
            notes=self.notes,
            mavlink_sent=self.sent,
            board_drops=self.board_drops,
            mavlink_drops=self.mavlink_drops,
            internal_errors=self.internal_errors,
            start_s=self.t0,
            runs=self.runs,
            seen=seen,
        )
