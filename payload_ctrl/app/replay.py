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
from collections import OrderedDict, deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from mypy_extensions import mypyc_attr

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.divergence import (
    TICK_TOLERANCE,
    Decision,
    Divergence,
    StreamDiff,
    answer_decision,
    board_decision,
    result_text,
)
from payload_ctrl.app.players import (
    BoardPlayer,
    EmulatedBoardPort,
    MavlinkPlayer,
    TimedPacket,
    TlogScan,
    header,
    scan_tlog,
    steady_board,
    steady_tlog,
)
from payload_ctrl.app.process import MAX_WAIT_S, SNAPSHOT_PERIOD_S, Endpoints, PayloadProcess
from payload_ctrl.app.recording import (
    LogError,
    RecordedRun,
    find_runs,
    iter_board_log,
    iter_tlog,
    to_us,
)
from payload_ctrl.board.protocol import (
    Command,
    DecoderCounters,
    Request,
)
from payload_ctrl.config import Config
from payload_ctrl.core.controller import Controller
from payload_ctrl.core.events import (
    ControlRequest,
    InputEvent,
    MagnetRequest,
    MoveRequest,
    OutputEvent,
    ParkRequest,
    RequestState,
    RequestUpdate,
    StatusText,
    StopRequest,
    TargetRefused,
    TargetUpdate,
)
from payload_ctrl.mavlink.ids import (
    MavResult,
)

STEP_S = 0.005
"""Simulated loop period (s) between recorded inputs (format 1, or the emulated board)."""
STALL_S = 2.5 * SNAPSHOT_PERIOD_S
"""A gap between the recorded loop's passes longer than this (s) is a stall: the loop takes the
core's status every ``SNAPSHOT_PERIOD_S``, so it did not run (stopped, or starved)."""
_MSG_ID_COMMAND_ACK = dialect.MAVLINK_MSG_ID_COMMAND_ACK
_MSG_ID_STATUSTEXT = dialect.MAVLINK_MSG_ID_STATUSTEXT
_RECENT = 64
"""Requests, answers and texts kept to explain a divergence (the latest ones)."""
_CAUSE_SLACK_S = 0.002
"""A decision recorded this soon before its input's record (the stamps of one pass) still
counts as caused by it."""

_SAME_FLIGHT_S = 60.0
"""A .board whose records lie further than this (s) outside the .tlog's time span is another
flight's (the board may come up late, or be unplugged a while, in the same flight)."""


def _utc(unix_s: float) -> str:
    """``2026-12-15 20:24:07 UTC``."""
    return datetime.fromtimestamp(unix_s, UTC).strftime("%Y-%m-%d %H:%M:%S UTC")


# ---------------------------------------------------------------- what a replay tells


@mypyc_attr(allow_interpreted_subclasses=True)  # the review and the tests subclass it
class ReplayListener:
    """Hears the replay as it runs (the review collects its series here); all no-ops."""

    def core_step(self, now: float, event: InputEvent, outputs: list[OutputEvent]) -> None:
        """The core took ``event`` at ``now`` (s) and gave ``outputs``."""

    def tick(self, now: float, process: PayloadProcess) -> None:
        """One pass of the loop has run at ``now`` (s)."""

    def board_command(self, side: str, decision: Decision) -> None:
        """A board command, ``side`` "recorded" or "reproduced"."""

    def answer(self, side: str, decision: Decision, result: int, refusal: int) -> None:
        """A final COMMAND_ACK (MAV_RESULT ``result``, PAYLOAD_REFUSAL ``refusal``)."""

    def divergence(self, divergence: Divergence, explanation: dict[str, Any]) -> None:
        """Recorded and reproduced differ here (``explanation``: as in the summary)."""


class _ObservedController(Controller):
    """The core, unchanged, with every step told to a listener."""

    def __init__(
        self, core: Controller, hear: Callable[[float, InputEvent, list[OutputEvent]], None]
    ) -> None:
        super().__init__(core.settings)
        self._hear = hear

    def step(self, now: float, event: InputEvent) -> list[OutputEvent]:
        outputs = super().step(now, event)
        self._hear(now, event, outputs)
        return outputs


# ---------------------------------------------------------------- the result


@dataclass
class ReplayResult:
    """What the replay did next to what was recorded (counts; times in s since the start)."""

    start_unix_s: float
    duration_s: float
    mavlink_inputs: int
    own_packets: int
    own_ids: list[tuple[int, int]]
    board_reports: int
    board: dict[str, int]
    answers: dict[str, int]
    divergences: int
    first_divergence: dict[str, Any] | None
    emulated_board: bool
    """Every run was replayed on the emulated board (nothing compared)."""
    notes: list[str]
    mavlink_sent: int
    board_drops: dict[str, int]
    mavlink_drops: dict[str, int]
    internal_errors: int
    start_s: float = math.nan
    """The first pass's time on the recording process's clock (s): what ``time_s`` values and
    the listeners' times are counted from."""
    runs: list[dict[str, Any]] = field(default_factory=list)
    """Each run of the recorded process (``summary``)."""
    seen: dict[str, int] = field(default_factory=dict)
    """How many runs, format 1 runs, runs cut short, stalls, wall clock steps and claimants to
    the arm's ids the recording held."""

    @property
    def same(self) -> bool:
        """Whether the reproduced decisions are the recorded ones (always, with an emulated
        board: there is nothing recorded to differ from)."""
        return self.divergences == 0

    def summary(self) -> dict[str, Any]:
        """Everything, as JSON-ready values."""
        return {
            "same": self.same,
            "divergences": self.divergences,
            "first_divergence": self.first_divergence,
            "duration_s": round(self.duration_s, 3),
            "start_unix_s": self.start_unix_s,
            "mavlink_inputs": self.mavlink_inputs,
            "own_packets": self.own_packets,
            "own_ids": [list(i) for i in self.own_ids],
            "board_reports": self.board_reports,
            "board_commands": self.board,
            "command_answers": self.answers,
            "emulated_board": self.emulated_board,
            "mavlink_sent": self.mavlink_sent,
            "board_drops": self.board_drops,
            "mavlink_drops": self.mavlink_drops,
            "internal_errors": self.internal_errors,
            "runs": self.runs,
            "seen": self.seen,
            "notes": self.notes,
        }


# ---------------------------------------------------------------- the replay


def describe_request(event: Any) -> str:
    """A request as a person would say it."""
    if isinstance(event, MoveRequest):
        x, y, z = event.target
        hold = ", then hold" if event.hold else ""
        return (
            f"move to {event.frame.value} ({x:.3f}, {y:.3f}, {z:.3f}) m, "
            f"magnet {event.magnet.name}{hold}"
        )
    if isinstance(event, MagnetRequest):
        return f"magnet {event.action.name}"
    if isinstance(event, ParkRequest):
        return "park"
    if isinstance(event, StopRequest):
        return "stop"
    if isinstance(event, ControlRequest):
        return "take control" if event.take else "release control"
    if isinstance(event, TargetUpdate):
        x, y, z = event.target
        return f"target {event.frame.value} ({x:.3f}, {y:.3f}, {z:.3f}) m"
    return type(event).__name__


REQUESTS = (MoveRequest, MagnetRequest, ParkRequest, StopRequest, ControlRequest)
_FINAL_STATES = {
    RequestState.DONE: "done",
    RequestState.FAILED: "failed",
    RequestState.REFUSED: "refused",
    RequestState.BUSY: "refused for now (busy)",
}


class _Explainer:
    """Keeps the latest requests, their outcomes and the texts, to say why a decision differs."""

    def __init__(self) -> None:
        self.requests: deque[tuple[float, Any]] = deque(maxlen=_RECENT)
        self.outcomes: OrderedDict[int, RequestUpdate] = OrderedDict()
        self.texts: deque[tuple[float, str]] = deque(maxlen=_RECENT)
        self.recorded_answers: deque[tuple[float, int, int, int, int, int]] = deque(maxlen=_RECENT)
        self.recorded_texts: deque[tuple[float, str]] = deque(maxlen=_RECENT)
        self.stream: _Stream | None = None
        """The latest target stream (streamed targets are a cause too)."""
        self.target_refusals: deque[tuple[float, str]] = deque(maxlen=_STREAM_KEPT)
        """What the core said of streamed targets it refused (or could not follow)."""

    def core_step(self, now: float, event: InputEvent, outputs: list[OutputEvent]) -> None:
        if isinstance(event, REQUESTS):
            self.requests.append((now, event))
        elif isinstance(event, TargetUpdate):
            stream = self.stream
            if stream is None or not stream.goes_on(now, event):
                self.stream = _Stream(now, event)
            else:
                stream.add(now, event)
        for out in outputs:
            if isinstance(out, RequestUpdate) and out.state in _FINAL_STATES:
                self.outcomes[out.request_id] = out
                if len(self.outcomes) > _RECENT:
                    self.outcomes.popitem(last=False)
            elif isinstance(out, StatusText):
                self.texts.append((now, out.text))
            elif isinstance(out, TargetRefused):
                self.target_refusals.append((now, f"{out.refusal.name}: {out.text}"))

    def explain(self, d: Divergence, t0: float) -> dict[str, Any]:
        t = d.time_s
        out: dict[str, Any] = {
            "stream": d.stream,
            "index": d.index,
            "kind": d.kind,
            "time_s": round(t - t0, 3),
            "recorded": d.recorded.text if d.recorded else None,
            "reproduced": d.reproduced.text if d.reproduced else None,
        }
        cause = next(
            ((rt, req) for rt, req in reversed(self.requests) if rt <= t + _CAUSE_SLACK_S), None
        )
        stream = self.stream
        streamed = stream.cause(t, cause[0] if cause else -math.inf, t0) if stream else None
        if stream is not None and streamed is not None:
            out["cause"] = streamed
            said = sorted((*self.texts, *self.target_refusals))
            texts = [text for tt, text in said if stream.first_s <= tt <= t + _CAUSE_SLACK_S]
            if texts:
                out["reason"] = texts[-1]
            return out
        if cause is None:
            out["cause"] = "no request before it: the core acted on its own (board or timer)"
            return out
        rt, req = cause
        who = f"{req.requester.sysid}/{req.requester.compid}"
        out["cause"] = f"{describe_request(req)} from {who} at {rt - t0:.3f} s"
        outcome = self.outcomes.get(getattr(req, "request_id", -1))
        if outcome is not None:
            refusal = f" ({outcome.refusal.name})" if outcome.refusal.value else ""
            out["reproduced_outcome"] = f"{_FINAL_STATES[outcome.state]}{refusal}"
            if outcome.text:
                out["reason"] = outcome.text
        else:
            out["reproduced_outcome"] = "still running at the divergence"
        who_ids = (req.requester.sysid, req.requester.compid)
        after = [
            a for a in self.recorded_answers if a[0] >= rt - _CAUSE_SLACK_S and a[4:] == who_ids
        ]
        final = [a for a in after if a[2] != MavResult.IN_PROGRESS]
        answer = final[0] if final else after[0] if after else None
        if answer is not None:
            out["recorded_answer"] = result_text(answer[2], answer[3])
        later_texts = [
            text for tt, text in self.recorded_texts if rt - _CAUSE_SLACK_S <= tt <= t + 0.5
        ]
        if later_texts:
            out["recorded_texts"] = later_texts[:4]
        if "reason" not in out:
            texts = [text for tt, text in self.texts if rt - _CAUSE_SLACK_S <= tt <= t + 0.5]
            if texts:
                out["reason"] = texts[0]
        return out


_STREAM_GAP_S = 1.0
"""Target updates further apart than this (s) are two streams."""


_STREAM_KEPT = 1024
"""Updates of a target stream kept to explain a difference (a difference is found a few
decisions after it is made: seconds of a stream later)."""


class _Stream:
    """A run of streamed targets from one sender in one frame: when it began, its latest ones
    (``_STREAM_KEPT``, with their times), how many came."""

    def __init__(self, now: float, update: TargetUpdate) -> None:
        self.first_s = now
        self.updates = 0
        self.recent: deque[tuple[float, TargetUpdate]] = deque(maxlen=_STREAM_KEPT)
        self.add(now, update)

    def add(self, now: float, update: TargetUpdate) -> None:
        self.updates += 1
        self.recent.append((now, update))

    def goes_on(self, now: float, update: TargetUpdate) -> bool:
        """Whether ``update`` at ``now`` continues this stream."""
        last_s, was = self.recent[-1]
        return (
            update.requester == was.requester
            and update.frame is was.frame
            and now - last_s <= _STREAM_GAP_S
        )

    def cause(self, t: float, request_s: float, t0: float) -> str | None:
        """This stream as the cause of a decision at ``t``, when it began after the latest
        request (at ``request_s``) and was still going then; else None."""
        if not request_s < self.first_s <= t + _CAUSE_SLACK_S:
            return None
        who = "{0.sysid}/{0.compid}".format(self.recent[-1][1].requester)
        began = f"a target stream from {who} from {self.first_s - t0:.3f} s"
        for later, (when, update) in enumerate(reversed(self.recent)):
            if when <= t + _CAUSE_SLACK_S:
                if t - when > _STREAM_GAP_S:
                    return None  # it had ended
                return (
                    f"{began}: {self.updates - later} updates, the latest at {when - t0:.3f} s:"
                    f" {describe_request(update)}"
                )
        return f"{began}, still going at {t - t0:.3f} s"  # its updates then are not kept


class _Answers:
    """Decodes the arm's COMMAND_ACKs and STATUSTEXTs out of packets (either side)."""

    def __init__(self) -> None:
        self._mav = dialect.MAVLink(None)
        self._mav.robust_parsing = True

    def decode(self, packet: bytes) -> Any | None:
        msg_id = header(packet)[0]
        if msg_id not in (_MSG_ID_COMMAND_ACK, _MSG_ID_STATUSTEXT):
            return None
        for msg in self._mav.parse_buffer(packet) or ():
            if msg.get_type() in ("COMMAND_ACK", "STATUSTEXT"):
                return msg
        return None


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
        self.explainer = _Explainer()
        self.first: list[dict[str, Any]] = []
        self.t0 = math.nan
        self.answers = _Answers()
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
        self.seen_seqs = {"recorded": deque(maxlen=_RECENT), "reproduced": deque(maxlen=_RECENT)}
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
            _check_same_flight(board_log, board, scan)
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
        for note in _claim_notes(scan):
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

        process.core = _ObservedController(process.core, hear)
        stalls: list[tuple[float, float]] = []
        if exact:
            assert isinstance(board, BoardPlayer)
            now = self._recorded_passes(process, mav, board, start, stalls)
        else:
            now = self._computed_passes(process, mav, board, start, stalls)
        process.close()
        if isinstance(board, BoardPlayer):
            board.finish()
        self.board_diff.finish()
        self.answer_diff.finish()
        _check_content(tlog, board_log, mav, board, process)
        self._tally(k, span, scan, mav, board, process, start, now, stalls)

    def _recorded_passes(
        self,
        process: PayloadProcess,
        mav: MavlinkPlayer,
        board: BoardPlayer,
        start: float,
        stalls: list[tuple[float, float]],
    ) -> float:
        """Run the process at each pass the recording holds, and only there (format 2): the
        same ``now`` and the same inputs in each as on the flight; a gap between passes is a
        gap here too. Returns the last pass's time."""
        step, listeners, progress = process.step, self.listeners, self.opts.on_progress
        cut = self.cut_s
        total = self.tlog.stat().st_size
        base = self.tlog_base
        next_progress = 0
        clock = self.clock
        now = start
        while now <= cut:
            clock[0] = mav.now = now
            step(now)
            for listener in listeners:
                listener.tick(now, process)
            if progress is not None and mav.bytes_read >= next_progress:
                progress(base + mav.bytes_read, total)
                next_progress = mav.bytes_read + (1 << 20)
            nxt = min(mav.next_time, board.next_pass_time(now))
            if not math.isfinite(nxt):
                break
            if nxt - now > STALL_S:
                stalls.append((now, nxt - now))
            now = max(now, nxt)  # the same: more packets at this pass than a pass reads
        return now

    def _computed_passes(
        self,
        process: PayloadProcess,
        mav: MavlinkPlayer,
        board: BoardPlayer | EmulatedBoardPort,
        start: float,
        stalls: list[tuple[float, float]],
    ) -> float:
        """Run the process as its loop would run on an idle machine: at each input, each timer
        and at least every ``MAX_WAIT_S`` (format 1, or the emulated board); a gap of more than
        ``STALL_S`` in the records is a stall, no pass in it. Returns the last pass's time."""
        step, listeners, progress = process.step, self.listeners, self.opts.on_progress
        core, component = process.core, process.component
        next_wakeup_s = core.next_wakeup_s
        played = board if isinstance(board, BoardPlayer) else None
        # as the live loop: it wakes for input, for timers, or after MAX_WAIT_S; the emulated
        # board runs on its own time: poll it often
        cap = MAX_WAIT_S if played is not None else STEP_S
        total = self.tlog.stat().st_size
        base = self.tlog_base
        next_progress = 0
        now = last = start
        last_record = start
        next_snapshot = -math.inf  # as the process's own: a snapshot every period
        clock = self.clock
        while True:
            now = to_us(now) / 1e6
            clock[0] = mav.now = now
            step(now)
            if now >= next_snapshot:
                next_snapshot = now + SNAPSHOT_PERIOD_S
            for listener in listeners:
                listener.tick(now, process)
            if progress is not None and mav.bytes_read >= next_progress:
                progress(base + mav.bytes_read, total)
                next_progress = mav.bytes_read + (1 << 20)
            nxt_input = mav.next_time
            if played is not None:
                nxt_input = min(nxt_input, played.next_time)
            if math.isfinite(nxt_input):
                last = now
                if nxt_input <= now:
                    last_record = nxt_input
                if nxt_input - max(last_record, now) > STALL_S and nxt_input > now:
                    stalls.append((now, nxt_input - now))  # the loop did not run in between
                    last_record = now = nxt_input
                    continue
                timers = min(next_wakeup_s(now), component.next_due_s, next_snapshot)
                if timers <= now:
                    timers = math.inf
                now = max(min(nxt_input, timers, now + cap), now + 1e-6)
                if now >= nxt_input:
                    last_record = nxt_input
            elif now < last + STEP_S:
                now = last + STEP_S
            else:
                break
        return now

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
                f"{name}: {end - start:.1f} s from {_utc(start + offset_s)}"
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


def _claim_notes(scan: TlogScan) -> list[str]:
    """What the log's other claimants to the arm's ids sent (each is an input, not the arm),
    and ids that sent as the arm at the same time."""
    arm = ", ".join(f"{s}/{c}" for s, c in sorted(scan.own)) or "not in the log"
    notes = [
        f"{sysid}/{compid} claimed to be the arm ({n} PAYLOAD_ARM_STATUS or arm HEARTBEAT "
        f"packets) and is not: the arm is {arm} (its CRC-valid HEARTBEATs with compid "
        f"{scan.compid}); what {sysid}/{compid} sent was an input"
        for (sysid, compid), n in sorted(scan.claims.items())
    ]
    if scan.rivals:
        both = " and ".join(f"{s}/{c}" for s, c in sorted(scan.rivals))
        notes.append(
            f"{both} sent the arm's HEARTBEAT at the same time: one of them is not the arm, and "
            "the log cannot say which (the packets of both are taken as the arm's)"
        )
    return notes


def vars_of(counters: DecoderCounters) -> dict[str, int]:
    """A decoder's counts by name."""
    return {
        "garbage_bytes": counters.garbage_bytes,
        "bad_checksum": counters.bad_checksum,
        "unknown_id": counters.unknown_id,
        "bad_length": counters.bad_length,
        "bad_value": counters.bad_value,
    }


def _check_same_flight(board_log: Path, board: BoardPlayer, scan: TlogScan) -> None:
    """A .board whose first record lies outside the .tlog's time span (its earliest to its
    latest record: a wall clock stepped back makes the last one earlier) is another flight's."""
    if board.first_us is None or math.isnan(scan.first_s):
        return
    first = board.first_us / 1e6
    if not scan.min_s - _SAME_FLIGHT_S <= first <= scan.max_s + _SAME_FLIGHT_S:
        raise LogError(
            board_log,
            f"foreign: its first record ({_utc(first)}) is not within the .tlog's "
            f"({_utc(scan.min_s)} to {_utc(scan.max_s)}): not the same flight",
        )


def _check_content(
    tlog: Path,
    board_log: Path,
    mav: MavlinkPlayer,
    board: BoardPlayer | EmulatedBoardPort,
    process: PayloadProcess,
) -> None:
    """A log whose records parse but hold nothing of ours is foreign: say so."""
    if mav.inputs and not process.codec.counters.packets and not mav.own_packets:
        raise LogError(tlog, f"foreign: none of its {mav.inputs} packets is a valid MAVLink packet")
    if (
        isinstance(board, BoardPlayer)
        and board.bytes_from_board
        and not board.from_board.counters.frames
    ):
        raise LogError(
            board_log,
            f"foreign: no board frame in the {board.bytes_from_board} bytes from the board "
            f"({board.from_board.counters.garbage_bytes} garbage bytes, "
            f"{board.from_board.counters.bad_checksum} bad checksums)",
        )
