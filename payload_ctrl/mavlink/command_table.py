"""The COMMAND protocol of the component: the table of handled commands and their answers.

A command addressed to us runs once: IN_PROGRESS with progress while the core works on it (a
quiet DO_GRIPPER gets only its final answer), then ACCEPTED / FAILED; a retry (``confirmation``
> 0, same parameters) or a repeat of the running command from its sender is answered as that
command; a different command of the same kind from the same sender while it runs gets
TEMPORARILY_REJECTED; bad parameters DENIED; unknown commands UNSUPPORTED; broadcasts that are
the autopilot's to answer are left alone. Times in s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from payload_ctrl.core.events import (
    ParkRequest,
    Refusal,
    Requester,
    RequestState,
    RequestUpdate,
    Severity,
    StopRequest,
)
from payload_ctrl.mavlink.commands import (
    CommandVerdict,
    gripper_is_us,
    identity,
    read_gripper,
    read_move,
)
from payload_ctrl.mavlink.component_config import (
    MAX_STREAM_PERIOD_S,
    MIN_STREAM_PERIOD_S,
    ComponentConfig,
    ComponentCounters,
    ComponentOutput,
    CoreRequest,
)
from payload_ctrl.mavlink.control import ControlLock
from payload_ctrl.mavlink.due_time import DueTime
from payload_ctrl.mavlink.ids import (
    COMMAND_NAMES,
    MAV_CMD_DO_GRIPPER,
    MAV_CMD_PAYLOAD_CONTROL,
    MAV_CMD_PAYLOAD_HOLD,
    MAV_CMD_PAYLOAD_MOVE,
    MAV_CMD_PAYLOAD_PARK,
    MAV_CMD_PAYLOAD_STOP,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_COMP_ID_ALL,
    MSG_ID_PAYLOAD_ARM_STATUS,
    MavResult,
)
from payload_ctrl.mavlink.messages import CommandAckOut, CommandEnvelope
from payload_ctrl.mavlink.publisher import OWN_STREAMS, Publisher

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

_WIRE_RESULT = {int(MavResult.NOT_IN_CONTROL): int(MavResult.DENIED)}
"""Results sent as another code that every client knows (the reason is in result_param2)."""
_MIN_PROGRESS_PERIOD_S = 0.1
"""IN_PROGRESS ACKs for a progress change come at most this often."""

_Handler = Callable[[float, CommandEnvelope, int], CoreRequest | CommandVerdict]
"""A command's handler: (now, command, request id) -> a core request, or an immediate answer."""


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


class CommandTable:
    """COMMAND_LONG / COMMAND_INT addressed to us: run, answer, remember for retries.

    Parameters
    ----------
    config
        Our compid and gripper instance, the IN_PROGRESS period, the request timeout and the
        retry memory (s), ``gripper_ack``, the configured status and mirror rates (Hz).
    counters, control, publisher, due
        The component's counters, control lock, publisher (texts, status pace, requested
        messages) and due time.
    """

    def __init__(
        self,
        config: ComponentConfig,
        counters: ComponentCounters,
        control: ControlLock,
        publisher: Publisher,
        due: DueTime,
    ) -> None:
        self._config = config
        self._counters = counters
        self._control = control
        self._publisher = publisher
        self._due = due
        self._commands: dict[tuple[int, int, int], _Command] = {}
        self._by_request: dict[int, _Command] = {}
        self._next_request_id = 1
        self._handlers: dict[int, _Handler] = {
            MAV_CMD_PAYLOAD_MOVE: self._move,
            MAV_CMD_PAYLOAD_HOLD: self._move,
            MAV_CMD_PAYLOAD_PARK: self._park,
            MAV_CMD_PAYLOAD_STOP: self._stop,
            MAV_CMD_DO_GRIPPER: self._gripper,
            MAV_CMD_PAYLOAD_CONTROL: self._take_control,
            MAV_CMD_SET_MESSAGE_INTERVAL: self._set_interval,
            MAV_CMD_REQUEST_MESSAGE: self._request_message,
        }
        if set(self._handlers) != set(COMMAND_NAMES):
            raise TypeError("the command table and COMMAND_NAMES name different commands")

    @property
    def busy(self) -> bool:
        """Commands running or remembered (their repeats and timeouts need the periodic pass)."""
        return bool(self._by_request or self._commands)

    @property
    def running_senders(self) -> list[Requester]:
        """The senders of running commands, oldest first."""
        return [record.source for record in self._by_request.values()]

    def on_command(self, now: float, env: CommandEnvelope, out: list[ComponentOutput]) -> None:
        """A command addressed to our system and component (or to all)."""
        source = env.source
        counters = self._counters
        broadcast = env.target_component == MAV_COMP_ID_ALL
        if env.command not in COMMAND_NAMES:
            if broadcast:
                # The autopilot answers broadcasts it knows; an UNSUPPORTED from us would confuse.
                counters.broadcasts_left += 1
                return
            counters.unsupported += 1
            out.append(CommandAckOut(source, env.command, MavResult.UNSUPPORTED))
            return
        cfg = self._config
        if broadcast and (
            (
                env.command == MAV_CMD_DO_GRIPPER
                and not gripper_is_us(env.params[0], cfg.compid, cfg.gripper_instance)
            )
            or (env.command == MAV_CMD_SET_MESSAGE_INTERVAL and env.params[0] not in OWN_STREAMS)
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
                verdict = CommandVerdict(
                    MavResult.TEMPORARILY_REJECTED, Refusal.BUSY, "already running"
                )
                self._finish_now(now, env, verdict, out, remember=False)
                return
        self._run(now, env, out)

    def _run(self, now: float, env: CommandEnvelope, out: list[ComponentOutput]) -> None:
        source = env.source
        command = env.command
        if command in _NEEDS_CONTROL and self._control.refuses(source):
            verdict = CommandVerdict(
                MavResult.NOT_IN_CONTROL, Refusal.NOT_IN_CONTROL, self._control.busy_text()
            )
            self._finish_now(now, env, verdict, out)
            return
        request_id = self._next_request_id
        answer = self._handlers[command](now, env, request_id)
        if isinstance(answer, CommandVerdict):
            self._finish_now(now, env, answer, out)
            return
        self._next_request_id += 1
        record = _Command(
            source, command, identity(env.params), env.frame, now, now, now, request_id
        )
        record.quiet = command == MAV_CMD_DO_GRIPPER and self._config.gripper_ack == "final"
        self._commands[(source.sysid, source.compid, command)] = record
        self._by_request[request_id] = record
        self._due.wake_by(now + self._config.in_progress_period_s)
        out.append(answer)

    def _finish_now(
        self,
        now: float,
        env: CommandEnvelope,
        verdict: CommandVerdict,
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
            self._counters.denied += 1
        elif verdict.result == MavResult.NOT_IN_CONTROL:
            self._counters.not_in_control += 1
        if verdict.refusal not in (Refusal.NONE, Refusal.BUSY):
            self._publisher.own_refusal(verdict.refusal)
        out.append(_ack_of(record))
        out.extend(verdict.follow)
        self._say_result(now, env.command, verdict.result, verdict.text, out)

    def _say_result(
        self, now: float, command: int, result: int, text: str, out: list[ComponentOutput]
    ) -> None:
        """A final answer's reason as a STATUSTEXT (INFO when accepted), if it has one."""
        if text:
            name = COMMAND_NAMES.get(command, str(command))
            severity = Severity.INFO if result == MavResult.ACCEPTED else Severity.WARNING
            self._publisher.text(now, severity, f"{name}: {text}", out)

    def _answer_again(self, now: float, record: _Command, out: list[ComponentOutput]) -> None:
        """A retry's answer: the command's state now (nothing for a quiet one still running)."""
        if record.quiet and record.result is None:
            return
        record.last_ack_s = now
        out.append(_ack_of(record))

    # ------------------------------------------------------------ the handled commands

    def _move(
        self, _now: float, env: CommandEnvelope, request_id: int
    ) -> CoreRequest | CommandVerdict:
        return read_move(env, request_id, hold=env.command == MAV_CMD_PAYLOAD_HOLD)

    def _park(self, _now: float, env: CommandEnvelope, request_id: int) -> CoreRequest:
        return ParkRequest(request_id, env.source)

    def _stop(self, _now: float, env: CommandEnvelope, request_id: int) -> CoreRequest:
        return StopRequest(request_id, env.source)

    def _gripper(
        self, _now: float, env: CommandEnvelope, request_id: int
    ) -> CoreRequest | CommandVerdict:
        cfg = self._config
        return read_gripper(env, request_id, cfg.compid, cfg.gripper_instance)

    def _take_control(self, _now: float, env: CommandEnvelope, _request_id: int) -> CommandVerdict:
        return self._control.command(env.source, env.params[0], env.params[1])

    def _set_interval(self, now: float, env: CommandEnvelope, _request_id: int) -> CommandVerdict:
        """MAV_CMD_SET_MESSAGE_INTERVAL for our status or its mirror: interval (us), -1 stops,
        0 restores the configured rate; else 10 ms to 5 s (100 Hz to 0.2 Hz)."""
        msg_id, interval_us = env.params[0], env.params[1]
        if msg_id not in OWN_STREAMS:
            return CommandVerdict(MavResult.DENIED, Refusal.OUT_OF_RANGE, f"no stream {msg_id:g}")
        configured = (
            self._config.status_rate_hz
            if msg_id == MSG_ID_PAYLOAD_ARM_STATUS
            else (self._config.mirror_rate_hz)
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
            return CommandVerdict(MavResult.DENIED, refusal, why)
        self._publisher.set_period(msg_id, period, now)
        return CommandVerdict(MavResult.ACCEPTED)

    def _request_message(
        self, now: float, env: CommandEnvelope, _request_id: int
    ) -> CommandVerdict:
        msg_id = env.params[0]
        if not msg_id.is_integer():
            refusal = Refusal.OUT_OF_RANGE if math.isfinite(msg_id) else Refusal.NOT_FINITE
            return CommandVerdict(MavResult.DENIED, refusal, f"message id {msg_id}")
        messages = self._publisher.requested(int(msg_id), now)
        if messages is None:
            return CommandVerdict(
                MavResult.DENIED, Refusal.OUT_OF_RANGE, f"no message {int(msg_id)}"
            )
        # The ACK comes first, then the message (MAVLink command protocol).
        return CommandVerdict(MavResult.ACCEPTED, follow=tuple(messages))

    # ------------------------------------------------------------ the core's word, time

    def on_request_update(
        self, now: float, update: RequestUpdate, out: list[ComponentOutput]
    ) -> None:
        """The core's word on a running command: progress, or its final state."""
        record = self._by_request.get(update.request_id)
        if record is None:
            self._counters.unmatched_updates += 1
            return
        record.last_word_s = now
        state = update.state
        if state is RequestState.IN_PROGRESS:
            pct = update.progress_pct
            progress = 255 if math.isnan(pct) else max(0, min(100, round(pct)))
            since_ack = now - record.last_ack_s
            due = not record.in_progress_sent or since_ack >= self._config.in_progress_period_s
            changed = progress != record.progress and since_ack >= _MIN_PROGRESS_PERIOD_S
            if (due or changed) and not record.quiet:
                record.in_progress_sent = True
                record.last_ack_s = now
                record.progress = progress
                out.append(_ack_of(record))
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
            self._publisher.last_refusal = update.refusal
        out.append(_ack_of(record))
        self._say_result(now, record.command, result, update.text, out)

    def housekeeping(self, now: float, out: list[ComponentOutput]) -> None:
        """Fail commands the core has been silent on, repeat IN_PROGRESS, forget old answers."""
        cfg = self._config
        for request_id, record in list(self._by_request.items()):
            if now - record.last_word_s > cfg.request_timeout_s:
                del self._by_request[request_id]
                self._counters.timed_out += 1
                record.result = int(MavResult.FAILED)
                record.result_param2 = int(Refusal.TIMEOUT)
                record.progress = 0
                record.finished_s = now
                self._publisher.last_refusal = Refusal.TIMEOUT
                out.append(_ack_of(record))
                name = COMMAND_NAMES.get(record.command, str(record.command))
                self._publisher.text(now, Severity.WARNING, f"{name}: no answer, failed", out)
            elif now - record.last_ack_s >= cfg.in_progress_period_s and not record.quiet:
                record.last_ack_s = now
                out.append(_ack_of(record))
        stale = [
            key
            for key, record in self._commands.items()
            if record.result is not None and now - record.finished_s > cfg.retry_memory_s
        ]
        for key in stale:
            del self._commands[key]


def _ack_of(record: _Command) -> CommandAckOut:
    if record.result is None:
        return CommandAckOut(record.source, record.command, MavResult.IN_PROGRESS, record.progress)
    result = _WIRE_RESULT.get(record.result, record.result)
    return CommandAckOut(
        record.source, record.command, result, record.progress, record.result_param2
    )


def _left_to_the_autopilot(env: CommandEnvelope) -> bool:
    """A broadcast MAV_CMD_REQUEST_MESSAGE for a message the autopilot answers too (HEARTBEAT,
    AUTOPILOT_VERSION ...): only our status and its mirror are ours to send to everyone."""
    return env.command == MAV_CMD_REQUEST_MESSAGE and env.params[0] not in OWN_STREAMS
