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
- saying whom answers are still owed (``owed_answers``), for a UDP server to keep answering;
- MAVLink FTP of the component metadata files (:class:`FtpServer`), COMPONENT_METADATA on
  request, and the events interface (:class:`EventWatch`: EVENT, REQUEST_EVENT answered from
  the history, CURRENT_EVENT_SEQUENCE at the heartbeat's pace).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from payload_ctrl.core.events import (
    Refusal,
    Requester,
    RequestUpdate,
    Severity,
    StatusText,
    TargetRefused,
    TargetUpdate,
    Tick,
    VehiclePosition,
)
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.mavlink.command_table import CommandTable
from payload_ctrl.mavlink.component_config import (
    ComponentConfig,
    ComponentCounters,
    ComponentInput,
    ComponentOutput,
)
from payload_ctrl.mavlink.control import ControlLock
from payload_ctrl.mavlink.due_time import DueTime
from payload_ctrl.mavlink.event_watch import EventWatch
from payload_ctrl.mavlink.ftp import FtpServer, VirtualTree
from payload_ctrl.mavlink.ids import FRAME_BY_NUMBER, MAV_COMP_ID_ALL
from payload_ctrl.mavlink.messages import (
    CommandAckSeen,
    CommandEnvelope,
    EventRequestIn,
    FtpReplyOut,
    FtpRequestIn,
    HeartbeatSeen,
    LinkDrop,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    TargetReceived,
)
from payload_ctrl.mavlink.params_iface import ParamStore
from payload_ctrl.mavlink.params_protocol import ParamCounters, ParamEncoding, ParamProtocol
from payload_ctrl.mavlink.publisher import Publisher
from payload_ctrl.mavlink.status import ArmStatusSnapshot
from payload_ctrl.mavlink.vehicle_link import VehicleLink

_VEHICLE_DATA = (AttitudeSample, VehiclePosition)
"""Core events the component passes on untouched (a tuple: the fastest isinstance check)."""


class MavlinkComponent:
    """The arm's MAVLink component (sans-I/O): routes each event to the part that owns it.

    The parts: :class:`VehicleLink` (our autopilot, the system id), :class:`CommandTable` (the
    COMMAND protocol), :class:`Publisher` (status, mirror, heartbeat, STATUSTEXT budget) and
    :class:`ParamProtocol`; here are the "addressed to us" check, who is in control, the
    streamed targets and the periodic pass that sets the one due time.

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
        self._due = DueTime()
        self._control = ControlLock(config.control_timeout_s)
        self._last_heard: dict[Requester, float] = {}
        self._publisher = Publisher(config, self.counters, self._control, self._params, self._due)
        self._vehicle = VehicleLink(config, self.counters, self._params, self._publisher, self._due)
        self._commands = CommandTable(
            config, self.counters, self._control, self._publisher, self._due
        )
        self._next_housekeeping_s = -math.inf
        tree = config.metadata.tree if config.metadata is not None else VirtualTree({})
        self.ftp = FtpServer(tree)
        self.events = EventWatch()
        self._holder: Requester | None = None
        self._control_lapsed = False
        self._next_event_sequence_s = -math.inf
        self._handlers: dict[type, Callable[[float, Any, list[ComponentOutput]], None]] = {
            AttitudeSample: self._on_vehicle_data,
            VehiclePosition: self._on_vehicle_data,
            HeartbeatSeen: self._on_heartbeat,
            CommandEnvelope: self._on_command,
            CommandAckSeen: self._vehicle.on_command_ack,
            TargetReceived: self._on_target,
            ParamRequestList: self._on_param_list,
            ParamRequestRead: self._on_param_read,
            ParamSet: self._on_param_set,
            LinkDrop: self._on_link_drop,
            RequestUpdate: self._on_request_update,
            FtpRequestIn: self._on_ftp,
            EventRequestIn: self._on_event_request,
            StatusText: self._on_core_text,
            TargetRefused: self._on_target_refused,
            ArmStatusSnapshot: self._on_snapshot,
            Tick: self._on_tick,
        }

    # ------------------------------------------------------------ public

    @property
    def sysid(self) -> int:
        """Our system id now (configured, or latched to the autopilot's)."""
        return self._vehicle.sysid

    @property
    def param_counters(self) -> ParamCounters:
        """What the PARAM protocol could not serve."""
        return self._params.counters

    @property
    def param_encoding(self) -> ParamEncoding:
        """How integer parameters are encoded now."""
        return self._params.encoding

    @property
    def next_due_s(self) -> float:
        """When the component next has periodic work (heartbeat, status, repeats, timeouts)."""
        return self._due.next_due_s

    @property
    def controller(self) -> Requester | None:
        """Who holds control of the arm, or None."""
        return self._control.holder

    @property
    def not_for_us_count(self) -> int:
        """Packets left alone as not ours: other targets, broadcasts left, echoes of our own."""
        return self._publisher.not_for_us_count

    @property
    def owed_answers(self) -> tuple[Requester, ...]:
        """Who is owed answers still to come, most important first: the controller, the
        senders of running commands (oldest first), the parameter list's listeners."""
        holder = self._control.holder
        running = self._commands.running_senders
        if holder is None and not running and not self._params.streaming:
            return ()
        senders = [holder] if holder is not None else []
        senders += running
        return tuple(dict.fromkeys([*senders, *self._params.listeners]))

    def step(self, now: float, event: ComponentInput) -> list[ComponentOutput]:
        """Handle one event at time ``now`` (s, monotonic) and return what it causes, in order.

        Periodic work (heartbeat, status, mirror, IN_PROGRESS repeats, timeouts, the parameter
        stream) runs in any step once due, so a :class:`Tick` is only needed when nothing else
        arrives.
        """
        due = self._due
        if isinstance(event, _VEHICLE_DATA) and now < due.next_due_s:
            return [event]  # the 100 Hz path: vehicle data goes straight on to the core
        out: list[ComponentOutput] = []
        handler = self._handlers.get(type(event))
        if handler is None:
            raise TypeError(f"MavlinkComponent cannot handle {type(event).__name__}")
        handler(now, event, out)
        if now >= due.next_due_s:
            self._periodic(now, out)
        if self._control.holder != self._holder:
            before, self._holder = self._holder, self._control.holder
            lapsed, self._control_lapsed = self._control_lapsed, False
            ms = self._publisher.time_boot_ms(now)
            out.extend(self.events.on_control(ms, before, self._holder, lapsed=lapsed))
        return out

    # ------------------------------------------------------------ who sent it, to whom

    def _heard(self, now: float, source: Requester) -> bool:
        """False for an echo of our own packets (counted); else note ``source`` as heard."""
        if source.sysid == self._vehicle.sysid and source.compid == self.config.compid:
            self.counters.echoes += 1
            return False
        self._last_heard[source] = now
        return True

    def _for_us(self, now: float, source: Requester, target_system: int, target: int) -> bool:
        """The "addressed to us" check: heard, and sent to our system (or 0) and component (or
        0); packets for others are counted and left alone."""
        if not self._heard(now, source):
            return False
        if target_system not in (0, self._vehicle.sysid) or target not in (
            MAV_COMP_ID_ALL,
            self.config.compid,
        ):
            self.counters.not_for_us += 1
            return False
        return True

    def _on_vehicle_data(
        self, _now: float, event: AttitudeSample | VehiclePosition, out: list[ComponentOutput]
    ) -> None:
        out.append(event)

    def _on_heartbeat(self, now: float, event: HeartbeatSeen, out: list[ComponentOutput]) -> None:
        if self._heard(now, event.source):
            self._vehicle.on_heartbeat(now, event, out)

    def _on_command(self, now: float, env: CommandEnvelope, out: list[ComponentOutput]) -> None:
        if self._for_us(now, env.source, env.target_system, env.target_component):
            self._commands.on_command(now, env, out)

    # ------------------------------------------------------------ targets

    def _on_target(self, now: float, event: TargetReceived, out: list[ComponentOutput]) -> None:
        source = event.source
        if not self._for_us(now, source, event.target_system, event.target_component):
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
            self._publisher.own_refusal(refusal)
            self._publisher.say_target_refused(now, refusal, why, out)
            return
        out.append(
            TargetUpdate(source, frame, event.position_m, event.time_boot_s, event.velocity_m_s)
        )

    def _on_target_refused(
        self, now: float, event: TargetRefused, out: list[ComponentOutput]
    ) -> None:
        ms = self._publisher.time_boot_ms(now)
        out.extend(self.events.on_refusal(now, ms, event.refusal, streamed=True))
        self.counters.targets_refused += 1
        self._publisher.last_refusal = event.refusal
        self._publisher.say_target_refused(now, event.refusal, event.text, out)

    # ------------------------------------------------------------ parameters

    def _on_param_list(
        self, now: float, event: ParamRequestList, out: list[ComponentOutput]
    ) -> None:
        if self._for_us(now, event.source, event.target_system, event.target_component):
            self._params.request_list(event.source)
            self._due.wake_by(now)

    def _on_param_read(
        self, now: float, event: ParamRequestRead, out: list[ComponentOutput]
    ) -> None:
        if self._for_us(now, event.source, event.target_system, event.target_component):
            values, why = self._params.read(event)
            out.extend(values)
            if why:
                self._publisher.text(now, Severity.WARNING, why, out)

    def _on_param_set(self, now: float, event: ParamSet, out: list[ComponentOutput]) -> None:
        if not self._for_us(now, event.source, event.target_system, event.target_component):
            return
        if self._control.refuses(event.source):
            self.counters.not_in_control += 1
            self._publisher.own_refusal(Refusal.NOT_IN_CONTROL)
            values, why = self._params.not_permitted(event, self._control.busy_text())
        else:
            values, why = self._params.set(event)
        out.extend(values)
        if why:
            self._publisher.text(now, Severity.WARNING, why, out)

    # ------------------------------------------------------------ core outputs, link drops

    def _on_core_text(self, now: float, event: StatusText, out: list[ComponentOutput]) -> None:
        out.extend(self.events.on_text(self._publisher.time_boot_ms(now), event))
        self._publisher.text(now, event.severity, event.text, out)

    def _on_request_update(
        self, now: float, update: RequestUpdate, out: list[ComponentOutput]
    ) -> None:
        ms = self._publisher.time_boot_ms(now)
        out.extend(self.events.on_refusal(now, ms, update.refusal, streamed=False))
        self._commands.on_request_update(now, update, out)

    def _on_snapshot(
        self, now: float, event: ArmStatusSnapshot, out: list[ComponentOutput]
    ) -> None:
        out.extend(self.events.on_snapshot(self._publisher.time_boot_ms(now), event))
        self._publisher.snapshot = event

    # ------------------------------------------------------------ FTP, events

    def _on_ftp(self, now: float, event: FtpRequestIn, out: list[ComponentOutput]) -> None:
        if self._for_us(now, event.source, event.target_system, event.target_component):
            for reply in self.ftp.handle(now, event.source, event.payload):
                out.append(FtpReplyOut(event.source, reply))

    def _on_event_request(
        self, now: float, event: EventRequestIn, out: list[ComponentOutput]
    ) -> None:
        if self._for_us(now, event.source, event.target_system, event.target_component):
            out.extend(
                self.events.log.request(event.source, event.first_sequence, event.last_sequence)
            )

    def _on_link_drop(self, _now: float, event: LinkDrop, _out: list[ComponentOutput]) -> None:
        self.counters.link_drops += event.count

    def _on_tick(self, _now: float, _event: Tick, _out: list[ComponentOutput]) -> None:
        return

    # ------------------------------------------------------------ periodic work

    def _periodic(self, now: float, out: list[ComponentOutput]) -> None:
        """Everything now due, in a fixed order; then the one due time, set anew."""
        cfg = self.config
        publisher = self._publisher
        publisher.start(now)
        publisher.publish_due(now, out)
        if now >= self._next_event_sequence_s:
            out.append(self.events.log.current())
            self._next_event_sequence_s = now + cfg.heartbeat_period_s
        self._vehicle.maybe_latch(now, out)
        publisher.digest_due(now, out)
        if now >= self._next_housekeeping_s:
            self._commands.housekeeping(now, out)
            self._lapse_control(now, out)
            self._next_housekeeping_s = now + min(0.1, cfg.in_progress_period_s)
        if self._params.streaming:
            out.extend(self._params.stream(now))
        self._vehicle.request_streams(now, out)
        busy = self._commands.busy or bool(self._control.holder)
        next_due = min(
            publisher.next_due_s,
            self._next_event_sequence_s,
            self._next_housekeeping_s if busy else math.inf,
            self._vehicle.next_due_s(now),
        )
        if self._params.streaming:
            next_due = min(next_due, now + 1.0 / cfg.param_rate_hz)
        self._due.reset(next_due)

    def _lapse_control(self, now: float, out: list[ComponentOutput]) -> None:
        """Free control when its holder has been silent for ``control_timeout_s``."""
        holder = self._control.holder
        lost = self._control.lapse(now, self._last_heard.get(holder) if holder else None)
        if lost is not None:
            self._control_lapsed = True
            text = f"{lost.sysid}/{lost.compid} lost: control free"
            self._publisher.text(now, Severity.WARNING, text, out)
