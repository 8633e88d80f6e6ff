"""Why a replayed decision differs from the recorded one: the latest requests, target streams,
outcomes, answers and texts kept (a bounded few), and the cause a difference is put down to.
Times are seconds on the recording process's clock; ``t0`` is the replay's first pass.
"""

from __future__ import annotations

import math
from collections import OrderedDict, deque
from typing import Any

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.divergence import Divergence, result_text
from payload_ctrl.app.players import header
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
from payload_ctrl.mavlink.ids import MavResult

_MSG_ID_COMMAND_ACK = dialect.MAVLINK_MSG_ID_COMMAND_ACK
_MSG_ID_STATUSTEXT = dialect.MAVLINK_MSG_ID_STATUSTEXT
RECENT = 64
"""Requests, answers and texts kept to explain a divergence (the latest ones)."""
_CAUSE_SLACK_S = 0.002
"""A decision recorded this soon before its input's record (the stamps of one pass) still
counts as caused by it."""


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


class Explainer:
    """Keeps the latest requests, their outcomes and the texts, to say why a decision differs."""

    def __init__(self) -> None:
        self.requests: deque[tuple[float, Any]] = deque(maxlen=RECENT)
        self.outcomes: OrderedDict[int, RequestUpdate] = OrderedDict()
        self.texts: deque[tuple[float, str]] = deque(maxlen=RECENT)
        self.recorded_answers: deque[tuple[float, int, int, int, int, int]] = deque(maxlen=RECENT)
        self.recorded_texts: deque[tuple[float, str]] = deque(maxlen=RECENT)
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
                if len(self.outcomes) > RECENT:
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


class AnswerDecoder:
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
