"""The arm as a MAVLink component, sans-I/O: ``step(now, event) -> outputs``.

It knows no sockets, no clock and no pymavlink: decoded events come in (from
:class:`payload_ctrl.mavlink.adapter.MavlinkCodec`), together with the core's outputs
(``RequestUpdate``, ``StatusText``, ``TargetRefused``), the core's status snapshot and ticks; out
go core requests (``MoveRequest`` ...), attitude and position for the core, and MAVLink messages
for the codec to encode. What it does (docs/mavlink.md has the user's view):

- identity: HEARTBEAT at ``heartbeat_period_s`` (type GRIPPER 48, autopilot INVALID 8,
  system_status from the arm state); the system id latched to the autopilot's when exactly one
  autopilot is heard within ``latch_window_s``, else the configured one;
- the COMMAND protocol: IN_PROGRESS with progress, then ACCEPTED / FAILED (DO_GRIPPER: only the
  final answer by default, ``gripper_ack``); a retry (``confirmation`` > 0, same parameters) or
  a repeat of the running command from its sender (a retransmission, whatever its
  confirmation) is answered as that command, never run twice; a different command of the same
  kind from the same sender while it runs gets TEMPORARILY_REJECTED; bad parameters DENIED
  with a STATUSTEXT; unknown commands UNSUPPORTED; other components' commands left alone;
- who is in control (gimbal protocol v2 pattern): motion and MAV_CMD_SET_MESSAGE_INTERVAL from
  anyone but the controller are refused, DENIED on the wire with the reason NOT_IN_CONTROL in
  ``result_param2`` (MAVSDK 4.1 and pymavlink 2.4.50 do not know MAV_RESULT_NOT_IN_CONTROL); a
  PARAM_SET gets PARAM_ERROR PERMISSION_DENIED, PARAM_VALUE with the value kept, a STATUSTEXT;
- status (the dialect's message and a standard mirror, paced by MAV_CMD_SET_MESSAGE_INTERVAL),
  STATUSTEXT rate-limited (long texts in MAVLink 2 chunks), the PARAM protocol against a
  :class:`ParamStore` with the integer encoding of the vehicle's autopilot, AUTOPILOT_VERSION
  saying which;
- asking our autopilot for ATTITUDE and LOCAL_POSITION_NED streams;
- saying whom answers are still owed (``owed_answers``), for a UDP server to keep answering.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from payload_ctrl.core.events import (
    ArmState,
    MagnetRequest,
    MoveRequest,
    ParkRequest,
    Refusal,
    Requester,
    RequestState,
    RequestUpdate,
    StatusText,
    StopRequest,
    TargetRefused,
    TargetUpdate,
    Tick,
    VehiclePosition,
)
from payload_ctrl.errors import ConfigError
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.mavlink.commands import Verdict, gripper_is_us, identity, read_gripper, read_move
from payload_ctrl.mavlink.control import ControlLock
from payload_ctrl.mavlink.ids import (
    COMMAND_NAMES,
    DEFAULT_COMPID,
    FRAME_BY_NUMBER,
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_INVALID,
    MAV_CMD_DO_GRIPPER,
    MAV_CMD_PAYLOAD_CONTROL,
    MAV_CMD_PAYLOAD_HOLD,
    MAV_CMD_PAYLOAD_MOVE,
    MAV_CMD_PAYLOAD_PARK,
    MAV_CMD_PAYLOAD_STOP,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_COMP_ID_ALL,
    MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
    MAV_PROTOCOL_CAPABILITY_MAVLINK2,
    MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
    MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
    MAV_TYPE_GCS,
    MAV_TYPE_GRIPPER,
    MIRROR_IDS,
    MSG_ID_AUTOPILOT_VERSION,
    MSG_ID_DEBUG_VECT,
    MSG_ID_HEARTBEAT,
    MSG_ID_NAMED_VALUE_FLOAT,
    MSG_ID_NAMED_VALUE_INT,
    MSG_ID_PAYLOAD_ARM_STATUS,
    MavResult,
    Severity,
)
from payload_ctrl.mavlink.messages import (
    ArmStatusOut,
    AutopilotVersionOut,
    CommandAckOut,
    CommandAckSeen,
    CommandEnvelope,
    CommandLongOut,
    DebugVectOut,
    HeartbeatOut,
    HeartbeatSeen,
    LinkDrop,
    MavlinkIn,
    MavlinkOut,
    NamedValueFloatOut,
    NamedValueIntOut,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    StatusTextOut,
    SysidChanged,
    TargetReceived,
)
from payload_ctrl.mavlink.params_iface import ParamStore
from payload_ctrl.mavlink.params_protocol import ParamCounters, ParamEncoding, ParamProtocol
from payload_ctrl.mavlink.rate import TokenBucket
from payload_ctrl.mavlink.refusal_digest import TargetRefusalDigest
from payload_ctrl.mavlink.status import ArmStatusSnapshot, StatusFlags

_SYSTEM_STATUS = {
    ArmState.BOOTING: 1,  # MAV_STATE_BOOT
    ArmState.PARKED: 3,  # MAV_STATE_STANDBY
    ArmState.IDLE: 3,
    ArmState.MOVING: 4,  # MAV_STATE_ACTIVE
    ArmState.HOLDING: 4,
    ArmState.FAULT: 5,  # MAV_STATE_CRITICAL
}

_NEEDS_CONTROL = frozenset(
    {
        MAV_CMD_DO_GRIPPER,
        MAV_CMD_PAYLOAD_MOVE,
        MAV_CMD_PAYLOAD_HOLD,
        MAV_CMD_PAYLOAD_PARK,
        MAV_CMD_SET_MESSAGE_INTERVAL,
    }
)
"""Commands only the controller may send while someone holds control: what moves the arm and
what others see (the status pace). STOP is for anyone; so are the read-only requests."""

_OWN_STREAMS = frozenset({MSG_ID_PAYLOAD_ARM_STATUS}) | MIRROR_IDS
"""The streams that are ours to pace and to send on request: the status and its mirror."""

_STATUSTEXT_LEN = 50
_STATUSTEXT_MAX_CHUNKS = 5
"""A text is cut to fit this many STATUSTEXT chunks (249 characters: the last one is short)."""
_WIRE_RESULT = {int(MavResult.NOT_IN_CONTROL): int(MavResult.DENIED)}
"""Results sent as another code that every client knows (the reason is in result_param2)."""
GRIPPER_ACK_STYLES = ("final", "progress")
"""``ComponentConfig.gripper_ack``: DO_GRIPPER answered with the final result only, or with
IN_PROGRESS first (see docs/mavlink.md: MAVSDK's Gripper plugin fails on IN_PROGRESS)."""
PARAM_ENCODINGS = ("auto", "bytewise", "c_cast")
"""``ComponentConfig.param_encoding``: follow the vehicle's autopilot, or fixed."""
_AGE_UNKNOWN_MS = 65535
_VEHICLE_DATA = (AttitudeSample, VehiclePosition)
"""Core events the component passes on untouched (a tuple: the fastest isinstance check)."""
MIN_STREAM_PERIOD_S = 0.01
"""Fastest status or mirror period MAV_CMD_SET_MESSAGE_INTERVAL may set (100 Hz)."""
MAX_STREAM_PERIOD_S = 5.0
"""Slowest status or mirror period it may set (0.2 Hz): slower is "off", which is -1."""
_MIN_PROGRESS_PERIOD_S = 0.1
"""IN_PROGRESS ACKs for a progress change come at most this often."""


CoreRequest = MoveRequest | ParkRequest | StopRequest | MagnetRequest
"""Requests the component hands to the core."""

ComponentInput = (
    AttitudeSample
    | VehiclePosition
    | MavlinkIn
    | RequestUpdate
    | StatusText
    | TargetRefused
    | ArmStatusSnapshot
    | Tick
)
"""What :meth:`MavlinkComponent.step` accepts."""

ComponentOutput = (
    MavlinkOut | CoreRequest | TargetUpdate | AttitudeSample | VehiclePosition | SysidChanged
)
"""What it returns: MAVLink messages to encode, events for the core, and identity changes."""


@dataclass(frozen=True, slots=True)
class ComponentConfig:
    """Identity, rates and timeouts of the MAVLink component (times in s, rates in Hz).

    Attributes
    ----------
    sysid
        System id used until (or instead of) latching the autopilot's.
    latch_sysid
        Latch the autopilot's system id when exactly one autopilot is heard.
    latch_window_s
        How long after the first autopilot heartbeat to listen for others before latching.
    compid
        Our component id (default :data:`DEFAULT_COMPID`).
    gripper_instance
        The MAV_CMD_DO_GRIPPER gripper id we answer besides our compid and 0 (None: none).
    heartbeat_period_s
        HEARTBEAT period.
    status_rate_hz
        PAYLOAD_ARM_STATUS rate (0: only on request).
    mirror_rate_hz
        Rate of the standard mirror (NAMED_VALUE_INT/FLOAT, DEBUG_VECT; 0: only on request).
    statustext_rate_hz, statustext_burst
        STATUSTEXT limit (average rate and burst); suppressed texts are counted and reported.
        ERROR and more severe texts have a budget of their own, as large: warnings cannot use
        it up. Streamed-target refusals are digested (``TargetRefusalDigest``): per reason, the
        first of a run, then one count every 2 s.
    in_progress_period_s
        How often a running command's IN_PROGRESS is repeated (keeps clients from retrying).
    request_timeout_s
        A running command with no word from the core for this long is failed.
    retry_memory_s
        How long a finished command is remembered to answer retries without running it again.
    control_timeout_s
        Control lapses when nothing was heard from the controller for this long.
    param_rate_hz, param_burst
        PARAM_VALUE pace while streaming the list (serial links are slow).
    signing_required
        Reported in the status flags (the codec enforces it).
    vehicle_streams
        ``(message id, rate Hz)`` pairs asked of our autopilot with MAV_CMD_SET_MESSAGE_INTERVAL
        once it is known (default ATTITUDE 50 Hz, LOCAL_POSITION_NED 10 Hz; empty: ask nothing).
    stream_request_timeout_s, stream_request_tries
        Wait for the autopilot's COMMAND_ACK, and how often to send each request.
    gripper_ack
        ``"final"``: MAV_CMD_DO_GRIPPER gets only its final answer (MAVSDK's Gripper takes the
        first ACK as the result and crashes on the next); ``"progress"``: IN_PROGRESS first.
    param_encoding
        Integer parameters in PARAM_VALUE / PARAM_SET: ``"auto"`` C-cast when our system's
        autopilot is ArduPilot, else bytewise; or ``"bytewise"`` / ``"c_cast"`` always.
    """

    sysid: int = 1
    latch_sysid: bool = True
    latch_window_s: float = 2.0
    compid: int = DEFAULT_COMPID
    gripper_instance: int | None = 1
    heartbeat_period_s: float = 1.0
    status_rate_hz: float = 10.0
    mirror_rate_hz: float = 2.0
    statustext_rate_hz: float = 2.0
    statustext_burst: int = 5
    in_progress_period_s: float = 0.5
    request_timeout_s: float = 60.0
    retry_memory_s: float = 10.0
    control_timeout_s: float = 10.0
    param_rate_hz: float = 200.0
    param_burst: int = 20
    signing_required: bool = False
    vehicle_streams: tuple[tuple[int, float], ...] = ((30, 50.0), (32, 10.0))
    stream_request_timeout_s: float = 1.0
    stream_request_tries: int = 3
    gripper_ack: str = "final"
    param_encoding: str = "auto"

    def __post_init__(self) -> None:
        if self.gripper_ack not in GRIPPER_ACK_STYLES:
            raise ConfigError(f"gripper_ack must be one of {GRIPPER_ACK_STYLES}")
        if self.param_encoding not in PARAM_ENCODINGS:
            raise ConfigError(f"param_encoding must be one of {PARAM_ENCODINGS}")
        for name in ("sysid", "compid"):
            value = getattr(self, name)
            if not 1 <= value <= 255:
                raise ConfigError(f"{name} must be 1-255, got {value}")
        if self.gripper_instance is not None and not 1 <= self.gripper_instance <= 255:
            raise ConfigError(f"gripper_instance must be 1-255, got {self.gripper_instance}")
        for name in (
            "latch_window_s",
            "heartbeat_period_s",
            "in_progress_period_s",
            "request_timeout_s",
            "retry_memory_s",
            "control_timeout_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"{name} must be a positive number of seconds, got {value}")
        for name in ("status_rate_hz", "mirror_rate_hz"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"{name} must be >= 0 Hz, got {value}")


@dataclass(slots=True)
class ComponentCounters:
    """What the component refused, ignored or dropped (nothing is dropped silently)."""

    commands: int = 0
    retries_answered: int = 0
    not_for_us: int = 0
    """Packets addressed to another system or component (commands, ACKs, targets, params)."""
    broadcasts_left: int = 0
    """Broadcast commands left to the autopilot (unknown to us, or naming another gripper or
    another message's interval)."""
    unsupported: int = 0
    denied: int = 0
    not_in_control: int = 0
    targets: int = 0
    targets_refused: int = 0
    own_refusals: int = 0
    unmatched_updates: int = 0
    timed_out: int = 0
    echoes: int = 0
    """Packets with our own sysid and compid (our own, come back through a router or a loop)."""
    link_drops: int = 0
    """Packets the codec dropped (:class:`LinkDrop`: garbage, bad CRC, signing refusals...)."""
    statustext_suppressed: int = 0


@dataclass(slots=True)
class _Command:
    """One command we answer: its identity for retries and its state."""

    source: Requester
    command: int
    params: tuple[float, ...]
    """The parameters with NaN as 0 (both mean unset), so a retry's compare equal."""
    frame: int | None
    received_s: float
    last_ack_s: float
    last_word_s: float
    request_id: int = 0
    progress: int = 255
    in_progress_sent: bool = False
    quiet: bool = False
    """Only the final answer is sent (no IN_PROGRESS: ``gripper_ack`` "final")."""
    result: int | None = None
    result_param2: int = 0
    finished_s: float = 0.0


@dataclass(slots=True)
class _StreamRequests:
    """MAV_CMD_SET_MESSAGE_INTERVAL requests to our autopilot, one at a time."""

    pending: list[tuple[int, float]]
    autopilot: Requester | None = None
    sent_s: float | None = None
    tries: int = 0


class MavlinkComponent:
    """The arm's MAVLink component (sans-I/O).

    Parameters
    ----------
    config
        Identity, rates and timeouts.
    params
        The parameter table the PARAM protocol serves.

    Examples
    --------
    >>> comp = MavlinkComponent(ComponentConfig(), params)          # doctest: +SKIP
    >>> for event in codec.decode(datagram):                        # doctest: +SKIP
    ...     for out in comp.step(now, event): route(out)
    """

    def __init__(self, config: ComponentConfig, params: ParamStore) -> None:
        self.config = config
        self.counters = ComponentCounters()
        self._params = ParamProtocol(params, config.param_rate_hz, config.param_burst)
        self._text_bucket = TokenBucket(config.statustext_rate_hz, config.statustext_burst)
        self._alarm_bucket = TokenBucket(config.statustext_rate_hz, config.statustext_burst)
        """The STATUSTEXT budget of ERROR and more severe texts (faults), apart from the rest."""
        self._target_texts = TargetRefusalDigest()
        self._sysid = config.sysid
        self._sysid_latched = False
        self._autopilots: dict[int, int] = {}
        """Autopilot system id -> its component id, as heard."""
        self._autopilot_kinds: dict[int, int] = {}
        """Autopilot system id -> its MAV_AUTOPILOT, as its latest HEARTBEAT says."""
        self._next_text_id = 1
        self._params.encoding = _fixed_encoding(config.param_encoding) or ParamEncoding.BYTEWISE
        self._first_autopilot_s: float | None = None
        self._streams = _StreamRequests(list(config.vehicle_streams))
        self._control = ControlLock(config.control_timeout_s)
        self._last_heard: dict[Requester, float] = {}
        self._commands: dict[tuple[int, int, int], _Command] = {}
        self._by_request: dict[int, _Command] = {}
        self._next_request_id = 1
        self._snapshot = ArmStatusSnapshot()
        self._last_refusal = Refusal.NONE
        self._start_s: float | None = None
        self._next_heartbeat_s = -math.inf
        self._next_status_s = -math.inf
        self._next_mirror_s = -math.inf
        self._next_housekeeping_s = -math.inf
        self._status_period_s = 1.0 / config.status_rate_hz if config.status_rate_hz else math.inf
        self._mirror_period_s = 1.0 / config.mirror_rate_hz if config.mirror_rate_hz else math.inf
        self._next_due_s = -math.inf
        self._handlers: dict[type, Callable[[float, Any, list[ComponentOutput]], None]] = {
            AttitudeSample: self._on_vehicle_data,
            VehiclePosition: self._on_vehicle_data,
            HeartbeatSeen: self._on_heartbeat,
            CommandEnvelope: self._on_command,
            CommandAckSeen: self._on_command_ack,
            TargetReceived: self._on_target,
            ParamRequestList: self._on_param_list,
            ParamRequestRead: self._on_param_read,
            ParamSet: self._on_param_set,
            LinkDrop: self._on_link_drop,
            RequestUpdate: self._on_request_update,
            StatusText: self._on_core_text,
            TargetRefused: self._on_target_refused,
            ArmStatusSnapshot: self._on_snapshot,
            Tick: self._on_tick,
        }

    # ------------------------------------------------------------ public

    @property
    def sysid(self) -> int:
        """Our system id now (configured, or latched to the autopilot's)."""
        return self._sysid

    @property
    def param_counters(self) -> ParamCounters:
        """What the PARAM protocol could not serve."""
        return self._params.counters

    @property
    def next_due_s(self) -> float:
        """When the component next has periodic work (heartbeat, status, repeats, timeouts)."""
        return self._next_due_s

    @property
    def controller(self) -> Requester | None:
        """Who holds control of the arm, or None."""
        return self._control.holder

    @property
    def owed_answers(self) -> tuple[Requester, ...]:
        """Who is owed answers still to come, most important first: the controller, the
        senders of running commands (oldest first), the parameter list's listeners."""
        holder = self._control.holder
        if holder is None and not self._by_request and not self._params.streaming:
            return ()
        senders = [holder] if holder is not None else []
        senders += [record.source for record in self._by_request.values()]
        return tuple(dict.fromkeys([*senders, *self._params.listeners]))

    def step(self, now: float, event: ComponentInput) -> list[ComponentOutput]:
        """Handle one event at time ``now`` (s, monotonic) and return what it causes, in order.

        Periodic work (heartbeat, status, mirror, IN_PROGRESS repeats, timeouts, the parameter
        stream) runs in any step once due, so a :class:`Tick` is only needed when nothing else
        arrives.
        """
        if isinstance(event, _VEHICLE_DATA) and now < self._next_due_s:
            return [event]  # the 100 Hz path: vehicle data goes straight on to the core
        out: list[ComponentOutput] = []
        handler = self._handlers.get(type(event))
        if handler is None:
            raise TypeError(f"MavlinkComponent cannot handle {type(event).__name__}")
        handler(now, event, out)
        if now >= self._next_due_s:
            self._periodic(now, out)
        return out

    # ------------------------------------------------------------ vehicle data and identity

    def _is_echo(self, source: Requester) -> bool:
        if source.sysid == self._sysid and source.compid == self.config.compid:
            self.counters.echoes += 1
            return True
        return False

    def _on_vehicle_data(
        self, _now: float, event: AttitudeSample | VehiclePosition, out: list[ComponentOutput]
    ) -> None:
        out.append(event)

    def _on_heartbeat(self, now: float, event: HeartbeatSeen, out: list[ComponentOutput]) -> None:
        source = event.source
        if self._is_echo(source):
            return
        self._last_heard[source] = now
        if event.autopilot == MAV_AUTOPILOT_INVALID or event.mav_type == MAV_TYPE_GCS:
            return
        if source.sysid not in self._autopilots:
            self._autopilots[source.sysid] = source.compid
            if self._first_autopilot_s is None:
                self._first_autopilot_s = now
            if self._sysid_latched and source.sysid != self._sysid:
                self._text(now, Severity.WARNING, f"second autopilot {source.sysid} ignored", out)
        self._note_autopilot_kind(source, event.autopilot)
        self._maybe_latch(now, out)

    def _maybe_latch(self, now: float, out: list[ComponentOutput]) -> None:
        if not self.config.latch_sysid and not self._sysid_latched:
            self._know_autopilot(now)
        if self._sysid_latched or not self.config.latch_sysid or self._first_autopilot_s is None:
            return
        if now - self._first_autopilot_s < self.config.latch_window_s:
            self._next_due_s = min(
                self._next_due_s, self._first_autopilot_s + self.config.latch_window_s
            )
            return
        self._sysid_latched = True
        if len(self._autopilots) == 1:
            (sysid,) = self._autopilots
            if sysid != self._sysid:
                self._sysid = sysid
                self._follow_autopilot_encoding()
                out.append(SysidChanged(sysid))
            self._text(now, Severity.INFO, f"sysid {sysid} (autopilot's)", out)
        else:
            heard = ",".join(str(s) for s in sorted(self._autopilots))
            self._text(now, Severity.WARNING, f"autopilots {heard}: keep sysid {self._sysid}", out)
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
        if self.config.param_encoding != "auto":
            return
        ardupilot = self._autopilot_kinds.get(self._sysid) == MAV_AUTOPILOT_ARDUPILOTMEGA
        self._params.encoding = ParamEncoding.C_CAST if ardupilot else ParamEncoding.BYTEWISE

    @property
    def param_encoding(self) -> ParamEncoding:
        """How integer parameters are encoded now."""
        return self._params.encoding

    def _know_autopilot(self, now: float) -> None:
        """Once our system's autopilot is known, start asking it for the vehicle streams."""
        streams = self._streams
        compid = self._autopilots.get(self._sysid)
        if streams.autopilot is None and compid is not None and streams.pending:
            streams.autopilot = Requester(self._sysid, compid)
            self._next_due_s = now

    # ------------------------------------------------------------ commands

    def _on_command(self, now: float, env: CommandEnvelope, out: list[ComponentOutput]) -> None:
        source = env.source
        if self._is_echo(source):
            return
        self._last_heard[source] = now
        counters = self.counters
        if env.target_system not in (0, self._sysid) or env.target_component not in (
            MAV_COMP_ID_ALL,
            self.config.compid,
        ):
            counters.not_for_us += 1
            return
        broadcast = env.target_component == MAV_COMP_ID_ALL
        if env.command not in COMMAND_NAMES:
            if broadcast:
                # The autopilot answers broadcasts it knows; an UNSUPPORTED from us would confuse.
                counters.broadcasts_left += 1
                return
            counters.unsupported += 1
            out.append(CommandAckOut(source, env.command, MavResult.UNSUPPORTED))
            return
        cfg = self.config
        if broadcast and (
            (
                env.command == MAV_CMD_DO_GRIPPER
                and not gripper_is_us(env.params[0], cfg.compid, cfg.gripper_instance)
            )
            or (env.command == MAV_CMD_SET_MESSAGE_INTERVAL and env.params[0] not in _OWN_STREAMS)
            or _left_to_the_autopilot(env)
        ):
            counters.broadcasts_left += 1
            return
        counters.commands += 1
        key = (source.sysid, source.compid, env.command)
        record = self._commands.get(key)
        if record is not None:
            same = record.params == identity(env.params) and record.frame == env.frame
            if same and (env.confirmation > 0 or record.result is None):
                # A retry, or a retransmission of the running command (MAVSDK re-sends with
                # confirmation 0): answer it as that command, never run it twice.
                counters.retries_answered += 1
                self._answer_again(now, record, out)
                return
            if record.result is None:
                verdict = Verdict(MavResult.TEMPORARILY_REJECTED, Refusal.BUSY, "already running")
                self._finish_now(now, env, verdict, out, remember=False)
                return
        self._run(now, env, out)

    def _on_command_ack(self, now: float, ack: CommandAckSeen, out: list[ComponentOutput]) -> None:
        streams = self._streams
        if (
            ack.command != MAV_CMD_SET_MESSAGE_INTERVAL
            or ack.source != streams.autopilot
            or (ack.target_system, ack.target_component) != (self._sysid, self.config.compid)
            or streams.sent_s is None
            or ack.result == MavResult.IN_PROGRESS
        ):
            self.counters.not_for_us += 1
            return
        msg_id, _rate = streams.pending.pop(0)
        if ack.result != MavResult.ACCEPTED:
            self._text(now, Severity.WARNING, f"autopilot refused stream {msg_id}", out)
        streams.sent_s, streams.tries = None, 0
        self._next_due_s = now

    def _request_streams(self, now: float, out: list[ComponentOutput]) -> None:
        """Send (or resend, or give up on) the first pending SET_MESSAGE_INTERVAL."""
        streams = self._streams
        cfg = self.config
        if streams.autopilot is None or not streams.pending:
            return
        if streams.sent_s is not None and now - streams.sent_s < cfg.stream_request_timeout_s:
            return
        msg_id, rate_hz = streams.pending[0]
        if streams.tries >= cfg.stream_request_tries:
            streams.pending.pop(0)
            streams.sent_s, streams.tries = None, 0
            self._text(now, Severity.WARNING, f"no answer for stream {msg_id}", out)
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

    def _run(self, now: float, env: CommandEnvelope, out: list[ComponentOutput]) -> None:
        source = env.source
        command = env.command
        if command in _NEEDS_CONTROL and self._control.refuses(source):
            verdict = Verdict(
                MavResult.NOT_IN_CONTROL, Refusal.NOT_IN_CONTROL, self._control.busy_text()
            )
            self._finish_now(now, env, verdict, out)
            return
        request_id = self._next_request_id
        answer = self._interpret(now, env, request_id)
        if isinstance(answer, Verdict):
            self._finish_now(now, env, answer, out)
            return
        self._next_request_id += 1
        record = _Command(
            source, command, identity(env.params), env.frame, now, now, now, request_id
        )
        record.quiet = command == MAV_CMD_DO_GRIPPER and self.config.gripper_ack == "final"
        self._commands[(source.sysid, source.compid, command)] = record
        self._by_request[request_id] = record
        self._next_due_s = min(self._next_due_s, now + self.config.in_progress_period_s)
        out.append(answer)

    def _finish_now(
        self,
        now: float,
        env: CommandEnvelope,
        verdict: Verdict,
        out: list[ComponentOutput],
        *,
        remember: bool = True,
    ) -> None:
        """Answer ``env`` at once with ``verdict`` (and remember it for retries)."""
        record = _Command(env.source, env.command, identity(env.params), env.frame, now, now, now)
        record.result = int(verdict.result)
        record.result_param2 = int(verdict.refusal)
        record.progress = 0
        record.finished_s = now
        if remember:
            self._commands[(env.source.sysid, env.source.compid, env.command)] = record
        if verdict.result == MavResult.DENIED:
            self.counters.denied += 1
        elif verdict.result == MavResult.NOT_IN_CONTROL:
            self.counters.not_in_control += 1
        if verdict.refusal not in (Refusal.NONE, Refusal.BUSY):
            self._own_refusal(verdict.refusal)
        out.append(self._ack_of(record))
        out.extend(verdict.follow)
        if verdict.text:
            name = COMMAND_NAMES.get(env.command, str(env.command))
            severity = Severity.INFO if verdict.result == MavResult.ACCEPTED else Severity.WARNING
            self._text(now, severity, f"{name}: {verdict.text}", out)

    def _ack_of(self, record: _Command) -> CommandAckOut:
        if record.result is None:
            return CommandAckOut(
                record.source, record.command, MavResult.IN_PROGRESS, record.progress
            )
        result = _WIRE_RESULT.get(record.result, record.result)
        return CommandAckOut(
            record.source, record.command, result, record.progress, record.result_param2
        )

    def _answer_again(self, now: float, record: _Command, out: list[ComponentOutput]) -> None:
        """A retry's answer: the command's state now (nothing for a quiet one still running)."""
        if record.quiet and record.result is None:
            return
        record.last_ack_s = now
        out.append(self._ack_of(record))

    def _interpret(
        self, now: float, env: CommandEnvelope, request_id: int
    ) -> CoreRequest | Verdict:
        """Turn a command into a core request, or an immediate verdict."""
        command = env.command
        source = env.source
        if command in (MAV_CMD_PAYLOAD_MOVE, MAV_CMD_PAYLOAD_HOLD):
            return read_move(env, request_id, hold=command == MAV_CMD_PAYLOAD_HOLD)
        if command == MAV_CMD_PAYLOAD_PARK:
            return ParkRequest(request_id, source)
        if command == MAV_CMD_PAYLOAD_STOP:
            return StopRequest(request_id, source)
        if command == MAV_CMD_DO_GRIPPER:
            cfg = self.config
            return read_gripper(env, request_id, cfg.compid, cfg.gripper_instance)
        if command == MAV_CMD_PAYLOAD_CONTROL:
            return self._control.command(source, env.params[0], env.params[1])
        if command == MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(now, env)
        return self._request_message(now, env)

    def _set_interval(self, now: float, env: CommandEnvelope) -> Verdict:
        """MAV_CMD_SET_MESSAGE_INTERVAL for our status or its mirror: interval (us), -1 stops,
        0 restores the configured rate; else 10 ms to 5 s (100 Hz to 0.2 Hz)."""
        msg_id, interval_us = env.params[0], env.params[1]
        if msg_id not in _OWN_STREAMS:
            return Verdict(MavResult.DENIED, Refusal.OUT_OF_RANGE, f"no stream {msg_id:g}")
        configured = (
            self.config.status_rate_hz
            if msg_id == MSG_ID_PAYLOAD_ARM_STATUS
            else (self.config.mirror_rate_hz)
        )
        if interval_us == -1.0:
            period = math.inf
        elif interval_us == 0.0:
            period = 1.0 / configured if configured else math.inf
        elif MIN_STREAM_PERIOD_S * 1e6 <= interval_us <= MAX_STREAM_PERIOD_S * 1e6:
            period = interval_us * 1e-6
        else:
            why = f"interval {interval_us:g} us"
            refusal = Refusal.NOT_FINITE if math.isnan(interval_us) else Refusal.OUT_OF_RANGE
            return Verdict(MavResult.DENIED, refusal, why)
        if msg_id == MSG_ID_PAYLOAD_ARM_STATUS:
            self._status_period_s, self._next_status_s = period, now
        else:
            self._mirror_period_s, self._next_mirror_s = period, now
        self._next_due_s = now
        return Verdict(MavResult.ACCEPTED)

    def _request_message(self, now: float, env: CommandEnvelope) -> Verdict:
        msg_id = env.params[0]
        if not msg_id.is_integer():
            refusal = Refusal.OUT_OF_RANGE if math.isfinite(msg_id) else Refusal.NOT_FINITE
            return Verdict(MavResult.DENIED, refusal, f"message id {msg_id}")
        producers: dict[int, Callable[[float], list[MavlinkOut]]] = {
            MSG_ID_HEARTBEAT: lambda t: [self._heartbeat()],
            MSG_ID_AUTOPILOT_VERSION: lambda t: [self._autopilot_version()],
            MSG_ID_PAYLOAD_ARM_STATUS: lambda t: [self._status(t)],
            MSG_ID_NAMED_VALUE_INT: self._mirror,
            MSG_ID_NAMED_VALUE_FLOAT: self._mirror,
            MSG_ID_DEBUG_VECT: self._mirror,
        }
        producer = producers.get(int(msg_id))
        if producer is None:
            return Verdict(MavResult.DENIED, Refusal.OUT_OF_RANGE, f"no message {int(msg_id)}")
        # The ACK comes first, then the message (MAVLink command protocol).
        return Verdict(MavResult.ACCEPTED, follow=tuple(producer(now)))

    def _on_request_update(
        self, now: float, update: RequestUpdate, out: list[ComponentOutput]
    ) -> None:
        record = self._by_request.get(update.request_id)
        if record is None:
            self.counters.unmatched_updates += 1
            return
        record.last_word_s = now
        state = update.state
        if state is RequestState.IN_PROGRESS:
            pct = update.progress_pct
            progress = 255 if math.isnan(pct) else max(0, min(100, round(pct)))
            since_ack = now - record.last_ack_s
            due = not record.in_progress_sent or since_ack >= self.config.in_progress_period_s
            changed = progress != record.progress and since_ack >= _MIN_PROGRESS_PERIOD_S
            if (due or changed) and not record.quiet:
                record.in_progress_sent = True
                record.last_ack_s = now
                record.progress = progress
                out.append(self._ack_of(record))
            record.progress = progress
            return
        if state is RequestState.DONE:
            result = MavResult.ACCEPTED
        elif state is RequestState.FAILED:
            result = MavResult.FAILED
        elif state is RequestState.BUSY:
            result = MavResult.TEMPORARILY_REJECTED
        elif update.refusal is Refusal.NOT_IN_CONTROL:
            result = MavResult.NOT_IN_CONTROL
        else:
            result = MavResult.DENIED
        del self._by_request[update.request_id]
        record.result = int(result)
        record.result_param2 = int(update.refusal)
        record.progress = 100 if result == MavResult.ACCEPTED else 0
        record.finished_s = now
        record.last_ack_s = now
        if update.refusal not in (Refusal.NONE, Refusal.BUSY):
            self._last_refusal = update.refusal
        out.append(self._ack_of(record))
        if update.text:
            name = COMMAND_NAMES.get(record.command, str(record.command))
            severity = Severity.INFO if result == MavResult.ACCEPTED else Severity.WARNING
            self._text(now, severity, f"{name}: {update.text}", out)

    # ------------------------------------------------------------ targets

    def _on_target(self, now: float, event: TargetReceived, out: list[ComponentOutput]) -> None:
        source = event.source
        if self._is_echo(source):
            return
        self._last_heard[source] = now
        if event.target_system not in (0, self._sysid) or event.target_component not in (
            MAV_COMP_ID_ALL,
            self.config.compid,
        ):
            self.counters.not_for_us += 1
            return
        self.counters.targets += 1
        refusal, why = Refusal.NONE, ""
        frame = FRAME_BY_NUMBER.get(event.frame)
        if self._control.refuses(source):
            refusal, why = Refusal.NOT_IN_CONTROL, "sender not in control"
        elif frame is None:
            refusal, why = Refusal.UNKNOWN_FRAME, f"unknown frame {event.frame}"
        elif not all(math.isfinite(v) for v in event.position_m):
            refusal, why = Refusal.NOT_FINITE, "position not finite"
        elif any(math.isinf(v) for v in event.velocity_m_s):
            refusal, why = Refusal.NOT_FINITE, "velocity infinite"
        if frame is None or refusal is not Refusal.NONE:
            self.counters.targets_refused += 1
            self._own_refusal(refusal)
            self._say_target_refused(now, refusal, why, out)
            return
        out.append(
            TargetUpdate(source, frame, event.position_m, event.time_boot_s, event.velocity_m_s)
        )

    def _on_target_refused(
        self, now: float, event: TargetRefused, out: list[ComponentOutput]
    ) -> None:
        self.counters.targets_refused += 1
        self._last_refusal = event.refusal
        self._say_target_refused(now, event.refusal, event.text, out)

    def _say_target_refused(
        self, now: float, refusal: Refusal, text: str, out: list[ComponentOutput]
    ) -> None:
        """A refused target in words, digested (``TargetRefusalDigest``); wake for its count."""
        for said in self._target_texts.refused(now, refusal, text):
            self._text(now, Severity.WARNING, said, out)
        self._next_due_s = min(self._next_due_s, self._target_texts.next_due_s)

    def _own_refusal(self, refusal: Refusal) -> None:
        self.counters.own_refusals += 1
        self._last_refusal = refusal

    # ------------------------------------------------------------ parameters

    def _param_for_us(
        self, now: float, event: ParamRequestList | ParamRequestRead | ParamSet
    ) -> bool:
        if self._is_echo(event.source):
            return False
        self._last_heard[event.source] = now
        if event.target_system not in (0, self._sysid) or event.target_component not in (
            MAV_COMP_ID_ALL,
            self.config.compid,
        ):
            self.counters.not_for_us += 1
            return False
        return True

    def _on_param_list(
        self, now: float, event: ParamRequestList, out: list[ComponentOutput]
    ) -> None:
        if self._param_for_us(now, event):
            self._params.request_list(event.source)
            self._next_due_s = now

    def _on_param_read(
        self, now: float, event: ParamRequestRead, out: list[ComponentOutput]
    ) -> None:
        if self._param_for_us(now, event):
            values, why = self._params.read(event)
            out.extend(values)
            if why:
                self._text(now, Severity.WARNING, why, out)

    def _on_param_set(self, now: float, event: ParamSet, out: list[ComponentOutput]) -> None:
        if not self._param_for_us(now, event):
            return
        if self._control.refuses(event.source):
            self.counters.not_in_control += 1
            self._own_refusal(Refusal.NOT_IN_CONTROL)
            values, why = self._params.not_permitted(event, self._control.busy_text())
        else:
            values, why = self._params.set(event)
        out.extend(values)
        if why:
            self._text(now, Severity.WARNING, why, out)

    # ------------------------------------------------------------ core outputs, status

    def _on_core_text(self, now: float, event: StatusText, out: list[ComponentOutput]) -> None:
        self._text(now, event.severity, event.text, out)

    def _on_snapshot(
        self, _now: float, event: ArmStatusSnapshot, _out: list[ComponentOutput]
    ) -> None:
        self._snapshot = event

    def _on_link_drop(self, _now: float, event: LinkDrop, _out: list[ComponentOutput]) -> None:
        self.counters.link_drops += event.count

    def _on_tick(self, _now: float, _event: Tick, _out: list[ComponentOutput]) -> None:
        return

    def _text(self, now: float, severity: int, text: str, out: list[ComponentOutput]) -> None:
        """Send a STATUSTEXT within the rate limit; suppressed ones are counted, then reported."""
        counters = self.counters
        bucket = self._alarm_bucket if severity <= Severity.ERROR else self._text_bucket
        if not bucket.take(now):
            counters.statustext_suppressed += 1
            return
        if counters.statustext_suppressed:
            dropped = counters.statustext_suppressed
            counters.statustext_suppressed = 0
            out.append(StatusTextOut(Severity.NOTICE, f"{dropped} texts dropped, latest:"))
        out.extend(self._statustext_chunks(int(severity), text))

    def _statustext_chunks(self, severity: int, text: str) -> list[StatusTextOut]:
        """``text`` as one STATUSTEXT, or as MAVLink 2 chunks (one nonzero id, chunk_seq 0..)
        when longer than 50 characters; the last chunk is shorter than 50 (empty if need be),
        which tells MAVProxy and QGroundControl the text is whole."""
        if len(text) <= _STATUSTEXT_LEN:
            return [StatusTextOut(severity, text)]
        text = text[: _STATUSTEXT_LEN * _STATUSTEXT_MAX_CHUNKS - 1]
        text_id = self._next_text_id
        self._next_text_id = text_id % 0xFFFF + 1
        pieces = [text[i : i + _STATUSTEXT_LEN] for i in range(0, len(text), _STATUSTEXT_LEN)]
        if len(pieces[-1]) == _STATUSTEXT_LEN:
            pieces.append("")
        return [StatusTextOut(severity, piece, text_id, seq) for seq, piece in enumerate(pieces)]

    def _autopilot_version(self) -> AutopilotVersionOut:
        """AUTOPILOT_VERSION: what we speak, and the parameter encoding in force."""
        capabilities = MAV_PROTOCOL_CAPABILITY_MAVLINK2 | MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        if self._params.encoding is ParamEncoding.C_CAST:
            capabilities |= MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        else:
            capabilities |= MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        return AutopilotVersionOut(capabilities, _FLIGHT_SW_VERSION)

    @property
    def not_for_us_count(self) -> int:
        """Packets left alone as not ours: other targets, broadcasts left, echoes of our own."""
        c = self.counters
        return c.not_for_us + c.broadcasts_left + c.echoes

    def _heartbeat(self) -> HeartbeatOut:
        status = _SYSTEM_STATUS.get(self._snapshot.arm_state, 0)
        return HeartbeatOut(MAV_TYPE_GRIPPER, MAV_AUTOPILOT_INVALID, status)

    def _time_boot_ms(self, now: float) -> int:
        start = self._start_s if self._start_s is not None else now
        return int((now - start) * 1000.0) & 0xFFFFFFFF

    def _flags(self) -> int:
        flags = self._snapshot.flags
        if self._control.holder is not None:
            flags |= StatusFlags.CONTROLLED
        if self.config.signing_required:
            flags |= StatusFlags.SIGNING_REQUIRED
        return int(flags)

    def _status(self, now: float) -> ArmStatusOut:
        s = self._snapshot
        controller = self._control.holder
        return ArmStatusOut(
            time_boot_ms=self._time_boot_ms(now),
            arm_state=int(s.arm_state),
            magnet_state=int(s.magnet),
            flags=self._flags(),
            joints_rad=s.joints_rad,
            goal_joints_rad=s.goal_joints_rad,
            end_effector_m=s.end_effector_m,
            phi_c_rad=s.phi_c_rad,
            refusal_count=(s.refusal_count + self.counters.own_refusals) & 0xFFFFFFFF,
            error_count=s.error_count & 0xFFFFFFFF,
            last_refusal=int(self._last_refusal),
            board_age_ms=_age_ms(s.board_age_s),
            attitude_age_ms=_age_ms(s.attitude_age_s),
            controller_sysid=controller.sysid if controller else 0,
            controller_compid=controller.compid if controller else 0,
            link_drop_count=self.counters.link_drops & 0xFFFFFFFF,
            roll_rad=s.roll_rad,
            pitch_rad=s.pitch_rad,
        )

    def _mirror(self, now: float) -> list[MavlinkOut]:
        """The status in standard messages that cross an autopilot (see docs/mavlink.md)."""
        st = self._status(now)
        ms = st.time_boot_ms
        usec = ms * 1000
        return [
            NamedValueIntOut(
                ms, "PC_STATE", st.arm_state | st.magnet_state << 8 | st.last_refusal << 16
            ),
            NamedValueIntOut(ms, "PC_FLAGS", st.flags),
            NamedValueIntOut(ms, "PC_CTRL", st.controller_sysid << 8 | st.controller_compid),
            NamedValueIntOut(ms, "PC_REFUSE", _int32(st.refusal_count)),
            NamedValueIntOut(ms, "PC_ERRORS", _int32(st.error_count)),
            NamedValueIntOut(ms, "PC_DROPS", _int32(st.link_drop_count)),
            NamedValueIntOut(ms, "PC_NOT4US", _int32(self.not_for_us_count)),
            NamedValueFloatOut(ms, "PC_PHI_C", st.phi_c_rad),
            DebugVectOut(usec, "PC_JOINTS", st.joints_rad),
            DebugVectOut(usec, "PC_GOAL", st.goal_joints_rad),
            DebugVectOut(usec, "PC_EE", st.end_effector_m),
            DebugVectOut(usec, "PC_ATT", (st.roll_rad, st.pitch_rad, math.nan)),
        ]

    # ------------------------------------------------------------ periodic work

    def _periodic(self, now: float, out: list[ComponentOutput]) -> None:
        cfg = self.config
        if self._start_s is None:
            self._start_s = now
        if now >= self._next_heartbeat_s:
            out.append(self._heartbeat())
            self._next_heartbeat_s = now + cfg.heartbeat_period_s
        if now >= self._next_status_s:
            if self._status_period_s < math.inf:
                out.append(self._status(now))
            self._next_status_s = now + self._status_period_s
        if now >= self._next_mirror_s:
            if self._mirror_period_s < math.inf:
                out.extend(self._mirror(now))
            self._next_mirror_s = now + self._mirror_period_s
        self._maybe_latch(now, out)
        for text in self._target_texts.due(now):
            self._text(now, Severity.WARNING, text, out)
        if now >= self._next_housekeeping_s:
            self._housekeeping(now, out)
            self._next_housekeeping_s = now + min(0.1, cfg.in_progress_period_s)
        if self._params.streaming:
            out.extend(self._params.stream(now))
        self._request_streams(now, out)
        busy = bool(self._by_request or self._commands or self._control.holder)
        next_due = min(
            self._next_heartbeat_s,
            self._next_status_s,
            self._next_mirror_s,
            self._next_housekeeping_s if busy else math.inf,
            self._target_texts.next_due_s,
        )
        if self._params.streaming:
            next_due = min(next_due, now + 1.0 / cfg.param_rate_hz)
        if not self._sysid_latched and self._first_autopilot_s is not None:
            next_due = min(next_due, self._first_autopilot_s + cfg.latch_window_s)
        streams = self._streams
        if streams.autopilot is not None and streams.pending:
            sent = streams.sent_s
            next_due = min(next_due, now if sent is None else sent + cfg.stream_request_timeout_s)
        self._next_due_s = next_due

    def _housekeeping(self, now: float, out: list[ComponentOutput]) -> None:
        cfg = self.config
        for request_id, record in list(self._by_request.items()):
            if now - record.last_word_s > cfg.request_timeout_s:
                del self._by_request[request_id]
                self.counters.timed_out += 1
                record.result = int(MavResult.FAILED)
                record.result_param2 = int(Refusal.TIMEOUT)
                record.progress = 0
                record.finished_s = now
                self._last_refusal = Refusal.TIMEOUT
                out.append(self._ack_of(record))
                name = COMMAND_NAMES.get(record.command, str(record.command))
                self._text(now, Severity.WARNING, f"{name}: no answer, failed", out)
            elif now - record.last_ack_s >= cfg.in_progress_period_s and not record.quiet:
                record.last_ack_s = now
                out.append(self._ack_of(record))
        stale = [
            key
            for key, record in self._commands.items()
            if record.result is not None and now - record.finished_s > cfg.retry_memory_s
        ]
        for key in stale:
            del self._commands[key]
        holder = self._control.holder
        lost = self._control.lapse(now, self._last_heard.get(holder) if holder else None)
        if lost is not None:
            self._text(now, Severity.WARNING, f"{lost.sysid}/{lost.compid} lost: control free", out)


def _left_to_the_autopilot(env: CommandEnvelope) -> bool:
    """A broadcast MAV_CMD_REQUEST_MESSAGE for a message the autopilot answers too (HEARTBEAT,
    AUTOPILOT_VERSION ...): only our status and its mirror are ours to send to everyone."""
    return env.command == MAV_CMD_REQUEST_MESSAGE and env.params[0] not in _OWN_STREAMS


_FLIGHT_SW_VERSION = 0x00010000
"""AUTOPILOT_VERSION flight_sw_version: 0.1.0 as major << 24 | minor << 16 | patch << 8."""


def _fixed_encoding(setting: str) -> ParamEncoding | None:
    """The encoding ``param_encoding`` fixes (None for "auto")."""
    return None if setting == "auto" else ParamEncoding(setting)


def _age_ms(age_s: float) -> int:
    """An age (s) as PAYLOAD_ARM_STATUS milliseconds (65535: none, unknown or older)."""
    if not (age_s >= 0.0 and age_s * 1000.0 < _AGE_UNKNOWN_MS):
        return _AGE_UNKNOWN_MS
    return round(age_s * 1000.0)


def _int32(value: int) -> int:
    """A counter clamped into NAMED_VALUE_INT's int32."""
    return min(value, 0x7FFFFFFF)
