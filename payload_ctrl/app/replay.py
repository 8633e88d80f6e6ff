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
)
from payload_ctrl.app.process import MAX_WAIT_S, SNAPSHOT_PERIOD_S, Endpoints, PayloadProcess
from payload_ctrl.app.recording import (
    LogError,
    iter_board_log,
    iter_tlog,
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
    TargetUpdate,
)
from payload_ctrl.mavlink.ids import (
    MavResult,
)

STEP_S = 0.005
"""Simulated loop period (s) between recorded inputs."""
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
    notes: list[str]
    mavlink_sent: int
    board_drops: dict[str, int]
    mavlink_drops: dict[str, int]
    internal_errors: int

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

    def core_step(self, now: float, event: InputEvent, outputs: list[OutputEvent]) -> None:
        if isinstance(event, REQUESTS):
            self.requests.append((now, event))
        for out in outputs:
            if isinstance(out, RequestUpdate) and out.state in _FINAL_STATES:
                self.outcomes[out.request_id] = out
                if len(self.outcomes) > _RECENT:
                    self.outcomes.popitem(last=False)
            elif isinstance(out, StatusText):
                self.texts.append((now, out.text))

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


def _timed(records: Iterable[tuple[int, bytes]]) -> Iterator[TimedPacket]:
    for time_us, packet in records:
        yield time_us / 1e6, packet


def replay(stem: Path, config: Config, options: ReplayOptions | None = None) -> ReplayResult:
    """Run the recording at ``stem`` (.tlog, and .board when there is one) through a fresh
    process; raise ``LogError`` for a log that cannot be read."""
    opts = options or ReplayOptions()
    tlog = stem.with_suffix(".tlog")
    board_log = stem.with_suffix(".board")
    if not tlog.is_file():
        raise LogError(tlog, "no such file")
    scan = scan_tlog(iter_tlog(tlog, on_truncated=lambda e: None), config.mavlink.compid)
    own = scan.own
    emulated = opts.emulate_board or not board_log.is_file()
    listeners = opts.listeners
    notes: list[str] = []
    truncated: Callable[[LogError], None] | None = None
    if opts.on_truncated is not None:
        on_truncated = opts.on_truncated

        def note_truncated(error: LogError) -> None:
            notes.append(f"{error} - the records before it are replayed")
            on_truncated(error)

        truncated = note_truncated

    explainer = _Explainer()
    first: list[dict[str, Any]] = []
    t0_box = [math.nan]

    def on_divergence(d: Divergence) -> None:
        if first and not listeners:
            return  # only the first is explained in the summary
        explained = explainer.explain(d, t0_box[0])
        if not first:
            first.append(explained)
        for listener in listeners:
            listener.divergence(d, explained)

    board_diff = StreamDiff("board commands", on_divergence)
    answer_diff = StreamDiff("command answers", on_divergence)
    seen_seqs: dict[str, deque[int]] = {
        "recorded": deque(maxlen=_RECENT),
        "reproduced": deque(maxlen=_RECENT),
    }
    pings = {"recorded": 0, "reproduced": 0}
    resends = {"recorded": 0, "reproduced": 0}
    commands = {"recorded": 0, "reproduced": 0}
    finals = {"recorded": 0, "reproduced": 0}
    answers = _Answers()

    def command(side: str, t: float, cmd: Command) -> None:
        if isinstance(cmd, Request):
            pings[side] += 1  # PING / INFO_REQUEST, link level: not a decision of the core
            return
        commands[side] += 1
        seqs = seen_seqs[side]
        again = cmd.seq in seqs
        if again:
            resends[side] += 1
        else:
            seqs.append(cmd.seq)
        decision = board_decision(t, cmd, again)
        for listener in listeners:
            listener.board_command(side, decision)
        if not emulated:
            (board_diff.add_recorded if side == "recorded" else board_diff.add_reproduced)(decision)

    sent = [0]

    def answer(side: str, t: float, packet: bytes) -> None:
        if side == "reproduced":
            sent[0] += 1
        msg = answers.decode(packet)
        if msg is None:
            return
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
        if msg.result == MavResult.IN_PROGRESS:
            return
        finals[side] += 1
        decision = answer_decision(t, msg.command, msg.result, msg.result_param2)
        for listener in listeners:
            listener.answer(side, decision, msg.result, msg.result_param2)
        if emulated:
            return  # nothing recorded to compare with
        if side == "recorded":
            answer_diff.add_recorded(decision)
        else:
            answer_diff.add_reproduced(decision)

    packets: Iterator[TimedPacket] = _timed(iter_tlog(tlog, on_truncated=truncated))
    extra = list(opts.extra_inputs)
    if extra:
        packets = heapq.merge(packets, iter(extra), key=lambda p: p[0])
    mav = MavlinkPlayer(
        packets,
        own,
        on_own=lambda t, p: answer("recorded", t, p),
        on_sent=lambda t, p: answer("reproduced", t, p),
    )
    board: BoardPlayer | EmulatedBoardPort
    if emulated:
        board = EmulatedBoardPort(on_sent=lambda t, c: command("reproduced", t, c))
        why = "asked for" if board_log.is_file() else "no .board file"
        notes.append(f"{why}: the board is the emulated one (what the arm would have done)")
        start = mav.next_time
    else:
        board = BoardPlayer(
            iter_board_log(board_log, on_truncated=truncated),
            on_recorded=lambda t, c: command("recorded", t, c),
            on_sent=lambda t, c: command("reproduced", t, c),
        )
        start = min(mav.next_time, board.next_time)
        _check_same_flight(board_log, board, scan)
    t0_box[0] = start
    if own and scan.compid != config.mavlink.compid:
        notes.append(
            f"the configuration's compid {config.mavlink.compid} is not the recording's "
            f"({scan.compid}): commands addressed to the recorded arm are not for this one"
        )
    notes.extend(_claim_notes(scan))
    clock = [start]
    process = PayloadProcess(
        config,
        None,
        Endpoints("replay", "replay"),
        clock=lambda: clock[0],
        wall=lambda: clock[0],
        transport=mav,
        board=board,
    )

    def hear(now: float, event: InputEvent, outputs: list[OutputEvent]) -> None:
        explainer.core_step(now, event, outputs)
        for listener in listeners:
            listener.core_step(now, event, outputs)

    process.core = _ObservedController(process.core, hear)
    total = tlog.stat().st_size
    progress = opts.on_progress
    next_progress = 0
    now = start
    last = start
    core, component = process.core, process.component
    step, next_wakeup_s = process.step, core.next_wakeup_s
    played = board if isinstance(board, BoardPlayer) else None
    # as the live loop: it wakes for input, for timers, or after MAX_WAIT_S; the emulated board
    # runs on its own time: poll it often
    cap = MAX_WAIT_S if played is not None else STEP_S
    isfinite = math.isfinite
    next_snapshot = -math.inf  # as the process's own: a snapshot every period from the first pass
    while True:
        mav.now = now
        step(now)
        if now >= next_snapshot:
            next_snapshot = now + SNAPSHOT_PERIOD_S
        for listener in listeners:
            listener.tick(now, process)
        if progress is not None and mav.bytes_read >= next_progress:
            progress(mav.bytes_read, total)
            next_progress = mav.bytes_read + (1 << 20)
        nxt_input = mav.next_time
        if played is not None:
            nxt_input = min(nxt_input, played.next_time)
        if isfinite(nxt_input):
            last = now
            timers = min(next_wakeup_s(now), component.next_due_s, next_snapshot)
            if timers <= now:
                timers = math.inf
            now = max(min(nxt_input, timers, now + cap), now + 1e-6)
        elif now < last + STEP_S:
            now = last + STEP_S
        else:
            break
        clock[0] = now
    process.close()
    if progress is not None:
        progress(total, total)
    if isinstance(board, BoardPlayer):
        board.finish()
    board_diff.finish()
    answer_diff.finish()
    _check_content(tlog, board_log, mav, board, process)
    return ReplayResult(
        start_unix_s=start,
        duration_s=now - start,
        mavlink_inputs=mav.inputs,
        own_packets=mav.own_packets,
        own_ids=sorted(own),
        board_reports=board.reports,
        board={
            "recorded": commands["recorded"],
            "reproduced": commands["reproduced"],
            "matched": board_diff.matched,
            "recorded_resends": resends["recorded"],
            "reproduced_resends": resends["reproduced"],
            "recorded_pings": pings["recorded"],
            "recorded_unreadable": getattr(board, "rejected_commands", 0),
        },
        answers={
            "recorded": finals["recorded"],
            "reproduced": finals["reproduced"],
            "matched": answer_diff.matched,
        },
        divergences=board_diff.divergences + answer_diff.divergences,
        first_divergence=first[0] if first else None,
        emulated_board=emulated,
        notes=notes,
        mavlink_sent=sent[0],
        board_drops={k: v for k, v in vars_of(board.drops).items() if v},
        mavlink_drops=dict(process.codec.counters.by_reason),
        internal_errors=process.internal_errors,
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
    """A .board whose first record lies outside the .tlog's time span is another flight's."""
    if board.first_us is None or math.isnan(scan.first_s):
        return
    first = board.first_us / 1e6
    if not scan.first_s - _SAME_FLIGHT_S <= first <= scan.last_s + _SAME_FLIGHT_S:
        raise LogError(
            board_log,
            f"foreign: its first record ({_utc(first)}) is not within the .tlog's "
            f"({_utc(scan.first_s)} to {_utc(scan.last_s)}): not the same flight",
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
