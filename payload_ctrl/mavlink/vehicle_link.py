"""The component's side of our vehicle: which autopilot is ours, and the streams asked of it.

The system id is latched to the autopilot's when exactly one autopilot is heard within
``latch_window_s`` (s), else the configured one is kept; the autopilot's kind (MAV_AUTOPILOT)
picks the PARAM integer encoding under ``param_encoding`` "auto"; once our autopilot is known it
is asked for the vehicle streams (MAV_CMD_SET_MESSAGE_INTERVAL, one at a time, with retries).
The attitude and position it sends pass the component untouched (the codec takes them only from
our autopilot; the core judges their age).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from payload_ctrl.core.events import Requester
from payload_ctrl.mavlink.component_config import (
    ComponentConfig,
    ComponentCounters,
    ComponentOutput,
)
from payload_ctrl.mavlink.due_time import DueTime
from payload_ctrl.mavlink.ids import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_INVALID,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_TYPE_GCS,
    MavResult,
    Severity,
)
from payload_ctrl.mavlink.messages import (
    CommandAckSeen,
    CommandLongOut,
    HeartbeatSeen,
    SysidChanged,
)
from payload_ctrl.mavlink.params_protocol import ParamEncoding, ParamProtocol
from payload_ctrl.mavlink.publisher import Publisher


@dataclass(slots=True)
class _StreamRequests:
    """MAV_CMD_SET_MESSAGE_INTERVAL requests to our autopilot, one at a time."""

    pending: list[tuple[int, float]]
    autopilot: Requester | None = None
    sent_s: float | None = None
    tries: int = 0


class VehicleLink:
    """Our autopilot as the component knows it: system id latch, kind, stream requests.

    Parameters
    ----------
    config
        The configured sysid, the latch window (s), ``param_encoding`` and the vehicle streams
        (message id, rate Hz) with their ACK timeout (s) and tries.
    counters
        The component's counters (ACKs not for us).
    params
        The PARAM protocol whose encoding follows the autopilot's kind.
    publisher
        Where texts go.
    due
        The component's due time, woken for the latch and the stream requests.
    """

    def __init__(
        self,
        config: ComponentConfig,
        counters: ComponentCounters,
        params: ParamProtocol,
        publisher: Publisher,
        due: DueTime,
    ) -> None:
        self._config = config
        self._counters = counters
        self._params = params
        self._publisher = publisher
        self._due = due
        self._sysid = config.sysid
        self._sysid_latched = False
        self._autopilots: dict[int, int] = {}
        """Autopilot system id -> its component id, as heard."""
        self._autopilot_kinds: dict[int, int] = {}
        """Autopilot system id -> its MAV_AUTOPILOT, as its latest HEARTBEAT says."""
        self._first_autopilot_s: float | None = None
        self._streams = _StreamRequests(list(config.vehicle_streams))
        params.encoding = _fixed_encoding(config.param_encoding) or ParamEncoding.BYTEWISE

    @property
    def sysid(self) -> int:
        """Our system id now (configured, or latched to the autopilot's)."""
        return self._sysid

    def on_heartbeat(self, now: float, event: HeartbeatSeen, out: list[ComponentOutput]) -> None:
        """Note an autopilot's HEARTBEAT (others' are not ours to follow)."""
        source = event.source
        if event.autopilot == MAV_AUTOPILOT_INVALID or event.mav_type == MAV_TYPE_GCS:
            return
        if source.sysid not in self._autopilots:
            self._autopilots[source.sysid] = source.compid
            if self._first_autopilot_s is None:
                self._first_autopilot_s = now
            if self._sysid_latched and source.sysid != self._sysid:
                self._publisher.text(
                    now, Severity.WARNING, f"second autopilot {source.sysid} ignored", out
                )
        self._note_autopilot_kind(source, event.autopilot)
        self.maybe_latch(now, out)

    def maybe_latch(self, now: float, out: list[ComponentOutput]) -> None:
        """Latch the system id once the window after the first autopilot has passed."""
        cfg = self._config
        if not cfg.latch_sysid and not self._sysid_latched:
            self._know_autopilot(now)
        if self._sysid_latched or not cfg.latch_sysid or self._first_autopilot_s is None:
            return
        if now - self._first_autopilot_s < cfg.latch_window_s:
            self._due.wake_by(self._first_autopilot_s + cfg.latch_window_s)
            return
        self._sysid_latched = True
        text = self._publisher.text
        if len(self._autopilots) == 1:
            (sysid,) = self._autopilots
            if sysid != self._sysid:
                self._sysid = sysid
                self._follow_autopilot_encoding()
                out.append(SysidChanged(sysid))
            text(now, Severity.INFO, f"sysid {sysid} (autopilot's)", out)
        else:
            heard = ",".join(str(s) for s in sorted(self._autopilots))
            text(now, Severity.WARNING, f"autopilots {heard}: keep sysid {self._sysid}", out)
        self._know_autopilot(now)

    def _note_autopilot_kind(self, source: Requester, autopilot: int) -> None:
        """The MAV_AUTOPILOT of each system's autopilot (its first heard component only)."""
        if self._autopilots.get(source.sysid) != source.compid:
            return
        if self._autopilot_kinds.get(source.sysid) != autopilot:
            self._autopilot_kinds[source.sysid] = autopilot
            self._follow_autopilot_encoding()

    def _follow_autopilot_encoding(self) -> None:
        """``param_encoding`` "auto": C-cast when our system's autopilot is ArduPilot (as
        ArduPilot, MAVSDK, MAVProxy and QGroundControl then expect), else bytewise."""
        if self._config.param_encoding != "auto":
            return
        ardupilot = self._autopilot_kinds.get(self._sysid) == MAV_AUTOPILOT_ARDUPILOTMEGA
        self._params.encoding = ParamEncoding.C_CAST if ardupilot else ParamEncoding.BYTEWISE

    def _know_autopilot(self, now: float) -> None:
        """Once our system's autopilot is known, start asking it for the vehicle streams."""
        streams = self._streams
        compid = self._autopilots.get(self._sysid)
        if streams.autopilot is None and compid is not None and streams.pending:
            streams.autopilot = Requester(self._sysid, compid)
            self._due.wake_by(now)

    # ------------------------------------------------------------ stream requests

    def on_command_ack(self, now: float, ack: CommandAckSeen, out: list[ComponentOutput]) -> None:
        """Our autopilot's answer to the pending stream request (any other ACK is not ours)."""
        streams = self._streams
        if (
            ack.command != MAV_CMD_SET_MESSAGE_INTERVAL
            or ack.source != streams.autopilot
            or (ack.target_system, ack.target_component) != (self._sysid, self._config.compid)
            or streams.sent_s is None
            or ack.result == MavResult.IN_PROGRESS
        ):
            self._counters.not_for_us += 1
            return
        msg_id, _rate = streams.pending.pop(0)
        if ack.result != MavResult.ACCEPTED:
            self._publisher.text(now, Severity.WARNING, f"autopilot refused stream {msg_id}", out)
        streams.sent_s, streams.tries = None, 0
        self._due.wake_by(now)

    def request_streams(self, now: float, out: list[ComponentOutput]) -> None:
        """Send (or resend, or give up on) the first pending SET_MESSAGE_INTERVAL."""
        streams = self._streams
        cfg = self._config
        if streams.autopilot is None or not streams.pending:
            return
        if streams.sent_s is not None and now - streams.sent_s < cfg.stream_request_timeout_s:
            return
        msg_id, rate_hz = streams.pending[0]
        if streams.tries >= cfg.stream_request_tries:
            streams.pending.pop(0)
            streams.sent_s, streams.tries = None, 0
            self._publisher.text(now, Severity.WARNING, f"no answer for stream {msg_id}", out)
            if not streams.pending:
                return
            msg_id, rate_hz = streams.pending[0]
        interval_us = 1e6 / rate_hz if rate_hz > 0 else -1.0  # -1: stop the stream
        params = (float(msg_id), interval_us, 0.0, 0.0, 0.0, 0.0, 0.0)
        out.append(
            CommandLongOut(streams.autopilot, MAV_CMD_SET_MESSAGE_INTERVAL, params, streams.tries)
        )
        streams.sent_s = now
        streams.tries += 1

    def next_due_s(self, now: float) -> float:
        """When the latch or a stream request next needs the periodic pass (s; inf: never)."""
        cfg = self._config
        next_due = math.inf
        if not self._sysid_latched and self._first_autopilot_s is not None:
            next_due = self._first_autopilot_s + cfg.latch_window_s
        streams = self._streams
        if streams.autopilot is not None and streams.pending:
            sent = streams.sent_s
            next_due = min(next_due, now if sent is None else sent + cfg.stream_request_timeout_s)
        return next_due


def _fixed_encoding(setting: str) -> ParamEncoding | None:
    """The encoding ``param_encoding`` fixes (None for "auto")."""
    return None if setting == "auto" else ParamEncoding(setting)
