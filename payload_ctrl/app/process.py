"""The payload-ctrl process: one loop owns every descriptor and timer around the sans-I/O parts.

::

    MAVLink bytes -> MavlinkCodec -> MavlinkComponent -> requests, attitude -> Controller
    Controller -> BoardCommandOut -> board protocol -> BoardLink (UART)
    BoardLink -> reports -> Controller -> RequestUpdate / StatusText -> MavlinkComponent -> bytes
    every 0.1 s: Controller.status -> ArmStatusSnapshot -> MavlinkComponent (status, mirror)

Everything that crosses an edge is recorded (``Recorder``): MAVLink packets both ways into the
.tlog; the bytes written to and read from the board, as they went, into the .board file. Each
record is stamped with the time of the loop's pass that handled it (the ``now`` the core got,
a whole number of microseconds), and a pass that handled something without a record of its own
leaves a marker: the recording holds every pass that did something, so a replay runs the same
passes at the same times. The magnet is never touched on the way out: stopping the process sends
nothing.
"""

from __future__ import annotations

import gc
import logging
import math
import os
import select
import time
from collections.abc import Callable, Collection
from pathlib import Path
from typing import Any

from payload_ctrl.app.board_reads import latest_reports
from payload_ctrl.app.param_changes import change_refusal, log_change
from payload_ctrl.app.ports import BoardPort, Endpoints, MavlinkPort
from payload_ctrl.app.recording import (
    FROM_BOARD,
    TO_BOARD,
    Recorder,
    boot_id,
    split_mavlink,
    to_us,
)
from payload_ctrl.app.snapshot import arm_status_snapshot
from payload_ctrl.app.upkeep import Upkeep
from payload_ctrl.app.wiring import (
    board_link,
    component_config,
    controller_settings,
    running_config,
    signing_config,
)
from payload_ctrl.board.convert import command_frame, magnet_frame, report_event
from payload_ctrl.board.reports import Report
from payload_ctrl.config import Config
from payload_ctrl.config.params import ParamTable
from payload_ctrl.core.controller import Controller
from payload_ctrl.core.events import (
    BoardCommandOut,
    InputEvent,
    MagnetCommandOut,
    OutputEvent,
    RequestState,
    RequestUpdate,
    Severity,
    StatusText,
    TargetRefused,
    TargetUpdate,
    Tick,
    VehiclePosition,
)
from payload_ctrl.errors import ConfigError, PayloadCtrlError
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.mavlink.adapter import MavlinkCodec
from payload_ctrl.mavlink.component import MavlinkComponent
from payload_ctrl.mavlink.component_config import (
    ComponentInput,
    ComponentOutput,
    CoreRequest,
)
from payload_ctrl.mavlink.drop_report import MavlinkDrops
from payload_ctrl.mavlink.messages import HeartbeatOut, MavlinkOut, SysidChanged
from payload_ctrl.mavlink.transport import MavlinkTransport
from payload_ctrl.mavlink.udp_server import PeerTable

log = logging.getLogger("payload_ctrl")

SNAPSHOT_PERIOD_S = 0.1
"""How often the core's status is handed to the MAVLink component (its status rate is 10 Hz)."""
MAX_WAIT_S = 0.05
"""Longest sleep of the loop; it wakes sooner for data and for the next timer that is due."""
MAX_READS_PER_STEP = 64
"""Datagrams (or stream chunks) taken from the MAVLink link in one pass of the loop."""

_TO_CORE = AttitudeSample | VehiclePosition | TargetUpdate | CoreRequest
_FROM_CORE_TO_COMPONENT = (RequestUpdate, StatusText, TargetRefused)


class PayloadProcess:
    """The whole controller process (construct, then ``run``; or drive ``step`` from a test).

    Parameters
    ----------
    config:
        The effective configuration.
    config_path:
        Where parameter changes are saved (None: kept in memory only).
    endpoints:
        MAVLink URL, board URL and recording stem (override the configuration's).
    clock, wall:
        Monotonic time for the loop, the core and the recording's flushes (``payload-ctrl run``
        gives ``AnchoredClock``: the Unix scale), and wall time for the recording's offset, the
        signing start and the check for wall clock steps (s). A ``step`` is given ``clock``'s
        time.
    """

    def __init__(
        self,
        config: Config,
        config_path: Path | None,
        endpoints: Endpoints,
        clock: Callable[[], float] = time.monotonic,
        wall: Callable[[], float] = time.time,
        *,
        transport: MavlinkPort | None = None,
        board: BoardPort | None = None,
    ) -> None:
        self._clock = clock
        self._pass_s = to_us(clock()) / 1e6
        """The current (or last) pass's time: what the recording stamps."""
        wall_skew_s = wall() - clock()
        self._handled = 0
        """Handlers run (``_guarded``): a pass that ran one handled something."""
        self.config = config
        self._start_config = config
        self.core = Controller(controller_settings(config))
        self.params = ParamTable(
            config,
            config_path,
            on_change=self._on_config_change,
            guard=lambda old, new: change_refusal(self.core, self._start_config, old, new),
        )
        ids = component_config(config)
        self.component = MavlinkComponent(ids, self.params)
        key = config.mavlink.signing_key_file
        key_path = Path(key) if key else None
        signing = signing_config(config, wall()) if key_path is not None else None
        self.codec = MavlinkCodec(ids.sysid, ids.compid, signing)
        self.transport: MavlinkPort = transport or MavlinkTransport(endpoints.mavlink_url)
        b = config.board
        self.board: BoardPort = board or board_link(config, endpoints.board_url)
        self.recorder = (
            _open_recorder(endpoints.log_stem, config.log.flush_interval_s, clock)
            if endpoints.log_stem is not None
            else None
        )
        if self.recorder is not None:
            self.board.on_bytes_in = lambda data: self._record_board(FROM_BOARD, data)
            self.board.on_bytes_out = lambda data: self._record_board(TO_BOARD, data)
            self.recorder.start_run(
                self._pass_s,
                wall(),
                {
                    "pid": os.getpid(),
                    "boot_id": boot_id(),
                    "sysid": config.mavlink.sysid,
                    "compid": config.mavlink.compid,
                },
            )
        self._arm = self.core.settings.arm
        self._stream_rest = b""
        self._next_snapshot_s = -math.inf
        peers = getattr(self.transport, "peer_table", None)  # udpin's (a log player has none)
        self._peers = peers if isinstance(peers, PeerTable) else None
        self.mavlink_drops = MavlinkDrops(
            self.codec.counters,
            self.component.counters,
            self._peers,
            self.codec.replay_guard,
        )
        """Every MAVLink-side counter of what was dropped or left alone (logged as it grows)."""
        self.upkeep = Upkeep(
            clock,
            wall,
            wall_skew_s,
            key_path=key_path,
            signing_timestamp=lambda: self.codec.signing_timestamp,
            recorder=self.recorder,
            board=self.board,
            mavlink_drops=self.mavlink_drops,
            say=self._component,
        )
        """The signing timestamp, the recording's health, wall clock steps, drop and state logs."""
        self.first_heartbeat_s: float | None = None
        self.started_s = self._pass_s
        self.unrecorded_bytes = 0
        self.unrecorded_board_bytes = 0
        """UART bytes the recording failed to take (each failure logged)."""
        self.internal_errors = 0
        """Unexpected exceptions caught by the loop (each logged with its traceback)."""
        self.statuses_superseded = 0
        """Board STATUSes not fed to the core because a later one came in the same read."""
        self._outbox: list[MavlinkOut] | None = None
        """MAVLink outputs held back while a datagram is handled (sent after its board frames)."""
        log.info(
            "payload-ctrl up: mavlink %s (sysid %s, compid %d), board %s at %d baud, recording %s",
            endpoints.mavlink_url,
            "latched" if config.mavlink.sysid == 0 else config.mavlink.sysid,
            ids.compid,
            endpoints.board_url,
            b.baud,
            endpoints.log_stem or "off",
        )

    # ------------------------------------------------------------------ one pass

    def step(self, now: float, readable: Collection[int] | None = None) -> None:
        """Serve what is ready: waiting input, timers that are due, output the wire can take.

        ``readable`` is what ``wait`` found readable; None (tests, replay) tries both links.
        With it, a link is read only when it has data and the board link is polled only when
        readable or when its own deadline (reconnect, timeouts) or a pending write asks for it,
        so an idle loop costs next to nothing. ``now`` is taken to the microsecond (as it is
        recorded), and a pass that handled something is in the recording.
        """
        now = to_us(now) / 1e6
        self._pass_s = now
        handled = self._handled
        # The board first: after a gap in the loop itself (a stalled process, a slow disk) the
        # statuses that came meanwhile are read before any other input can make the core judge
        # the board silent (a gap in the loop is not a board fault).
        board_fd = self.board.fileno()
        if (
            readable is None
            or board_fd is None
            or board_fd in readable
            or self.board.wants_write()
            or self.board.next_deadline(now) <= now
        ):
            reports = self.board.poll(now)
            if reports:
                kept = latest_reports(reports, self._arm)
                self.statuses_superseded += len(reports) - len(kept)
                for report in kept:
                    self._guarded(self._board_report, now, report)
        mav_fd = self.transport.fileno()
        if readable is None or mav_fd is None or mav_fd in readable:
            # One datagram per pass when select said so (the next select returns at once if
            # more wait); up to a bound otherwise, so a flood cannot starve the rest.
            reads = 1 if readable is not None and self.transport.is_datagram else MAX_READS_PER_STEP
            for _ in range(reads):
                data = self.transport.recv()
                if not data:
                    break
                self._guarded(self._mavlink_in, now, data)
        if self.core.next_wakeup_s(now) <= now:
            self._guarded(self._core, now, Tick())
        if self.component.next_due_s <= now:
            self._guarded(self._component, now, Tick())
        if now >= self._next_snapshot_s:
            self._next_snapshot_s = now + SNAPSHOT_PERIOD_S
            self._guarded(self._refresh_snapshot, now, None)
            upkeep = self.upkeep
            upkeep.log_state_changes((self.core.arm_state, self.core.magnet_state))
            upkeep.log_board_drops(now)
            upkeep.log_mavlink_drops(now)
            self._guarded(upkeep.check_recording, now, None)
            upkeep.check_wall_clock(now)
        if self.upkeep.signing_due(now):
            self._guarded(self.upkeep.store_signing_timestamp, now, None)
        self._keep_answering()
        if self.recorder is not None and self._handled != handled:
            self.recorder.mark_pass(now)

    def _keep_answering(self) -> None:
        """The UDP server keeps answering whom the component owes answers (after what was sent:
        a final answer goes out before its sender may be let go)."""
        if self._peers is not None:
            self._peers.keep(self.component.owed_answers)

    def wait(self, now: float) -> set[int]:
        """Sleep until a link is readable or a timer is due (at most ``MAX_WAIT_S``).

        Returns the readable descriptors (for ``step``).
        """
        # Deadlines already past were served by the step just run: only future ones count.
        due = min(
            (
                t
                for t in (
                    self.core.next_wakeup_s(now),
                    self.component.next_due_s,
                    self.board.next_deadline(now),
                    self._next_snapshot_s,
                )
                if t > now
            ),
            default=now + MAX_WAIT_S,
        )
        timeout = min(MAX_WAIT_S, due - now)
        fds = [fd for fd in (self.transport.fileno(), self.board.fileno()) if fd is not None]
        board_fd = self.board.fileno()
        writes = [board_fd] if board_fd is not None and self.board.wants_write() else []
        if not fds:
            time.sleep(timeout)
            return set()
        ready, _, _ = select.select(fds, writes, [], timeout)
        return set(ready)

    def run(self, should_stop: Callable[[], bool]) -> None:
        """The loop, until ``should_stop()``; then ``close``.

        What start-up built (modules, configuration, tables) is moved out of the garbage
        collector's reach first (``gc.freeze``): a full collection then walks only what the loop
        itself allocates (measured: 0.3 ms instead of 12-13 ms for the start-up heap). The loop
        allocates little that lives: at the bench's rates no collection ran at all.
        """
        gc.collect()
        gc.freeze()
        try:
            readable: set[int] | None = None
            while not should_stop():
                self.step(self._clock(), readable)
                readable = self.wait(self._clock())
        finally:
            gc.unfreeze()
            self.close()

    def close(self) -> None:
        """Flush the recording and close the links; nothing is sent to the board."""
        log.info("payload-ctrl stopping; the magnet is left as it is")
        self.upkeep.log_final_counts(self.unrecorded_bytes)
        if self.upkeep.key_path is not None:
            self._guarded(self.upkeep.store_signing_timestamp, self._clock(), None)
        self.board.close()
        self.transport.close()
        if self.recorder is not None:
            self.recorder.close(self._pass_s)
            self.upkeep.log_losses()

    def _guarded(self, handler: Callable[[float, Any], None], now: float, item: Any) -> None:
        """Run one handler; an unexpected exception is logged and counted, never fatal.

        One bad message must not take the controller (and the arm's safety checks) down: the
        loop goes on with the next input; the core's state is whatever its last complete step
        left, and the core only ever sends goals it has checked.
        """
        self._handled += 1
        try:
            handler(now, item)
        except Exception:
            self.internal_errors += 1
            log.exception("internal error handling %s (the loop goes on)", type(item).__name__)

    # ------------------------------------------------------------------ routing

    def _mavlink_in(self, now: float, data: bytes) -> None:
        """Handle what arrived: board frames go out first, then the input is recorded and the
        MAVLink answers are sent (in that order, so the .tlog keeps cause before effect)."""
        outbox: list[MavlinkOut] = []
        self._outbox = outbox
        try:
            for event in self.codec.decode(data, packet_boundary=self.transport.is_datagram):
                self._component(now, event)
        finally:
            self._outbox = None
            # each on its own: a failing recording must not cost the answers, nor one answer
            # the others (the board frames are out already)
            if self.recorder is not None:
                self._guarded(self._record_input, now, data)
            for out in outbox:
                self._guarded(self._send_mavlink, now, out)
            self._keep_answering()

    def _record_input(self, now: float, data: bytes) -> None:
        """Record the packets of ``data`` (a stream's partial packet waits for its rest)."""
        assert self.recorder is not None
        packets, rest, skipped = split_mavlink(self._stream_rest + data)
        self._stream_rest = b"" if self.transport.is_datagram else rest
        self.unrecorded_bytes += skipped + (len(rest) if self.transport.is_datagram else 0)
        for packet in packets:
            self.recorder.mavlink(now, packet)

    def _record_board(self, direction: int, data: bytes) -> None:
        """Record bytes that crossed the UART (called by the link as they cross).

        A failing recording (a full disk) is logged and counted, never raised into the link:
        there it would cost the bytes read their decoding, or have the link write again what
        the port already took, or stop the loop (the link's poll is not guarded).
        """
        assert self.recorder is not None
        try:
            self.recorder.board(self._pass_s, direction, data)
        except Exception:
            self.internal_errors += 1
            self.unrecorded_board_bytes += len(data)
            log.exception("internal error: %d board bytes not recorded", len(data))

    def _refresh_snapshot(self, now: float, _: None) -> None:
        """Give the component the core's state as of ``now`` (its status and mirror show it)."""
        self._component(now, arm_status_snapshot(self.core.status(now)))

    def _board_report(self, now: float, report: Report) -> None:
        self._core(now, report_event(report, self._arm))

    def _component(self, now: float, event: ComponentInput) -> None:
        for out in self.component.step(now, event):
            self._guarded(self._route_component, now, out)

    def _route_component(self, now: float, out: ComponentOutput) -> None:
        if type(out) is AttitudeSample:  # the 100 Hz stream first
            self._core(now, out)
        elif isinstance(out, SysidChanged):
            self.codec.sysid = out.sysid
            log.info("system id latched to the autopilot's: %d", out.sysid)
        elif isinstance(out, CoreRequest):
            try:
                outputs = self.core.step(now, out)
            except Exception:
                # The core did not take it: the command is answered FAILED, not left running
                # until its timeout. (Once the core has taken a request, its own updates answer
                # it, whatever happens to the routing of its outputs.)
                failed = RequestUpdate(
                    out.request_id, RequestState.FAILED, text="internal error (logged)"
                )
                self._component(now, failed)
                raise
            self._route_core_outputs(now, outputs)
        elif isinstance(out, _TO_CORE):
            self._core(now, out)
        elif self._outbox is not None:
            self._outbox.append(out)
        else:
            self._send_mavlink(now, out)

    def _send_mavlink(self, now: float, out: MavlinkOut) -> None:
        try:
            packet = self.codec.encode(out)
        except PayloadCtrlError as exc:
            log.warning("not sent: %s", exc)
            return
        self.transport.send(packet)
        if self.recorder is not None:
            self.recorder.mavlink(now, packet)
        if self.first_heartbeat_s is None and isinstance(out, HeartbeatOut):
            self.first_heartbeat_s = now - self.started_s

    def _core(self, now: float, event: InputEvent) -> None:
        self._route_core_outputs(now, self.core.step(now, event))

    def _route_core_outputs(self, now: float, outputs: list[OutputEvent]) -> None:
        if not outputs:  # most steps (an attitude sample, a STATUS) give nothing
            return
        # the board's frame first: the arm waits for it; the answers and texts can follow
        outputs.sort(key=_board_commands_first)
        if any(type(out) is RequestUpdate for out in outputs):
            # A request's answer must never be followed by a status older than it (an ACCEPTED
            # release, then "magnet DEMAGNETISING"): the component takes the state first.
            self._guarded(self._refresh_snapshot, now, None)
        for out in outputs:  # each on its own: one that fails must not cost the others
            self._guarded(self._route_core, now, out)

    def _route_core(self, now: float, out: OutputEvent) -> None:
        if isinstance(out, BoardCommandOut | MagnetCommandOut):
            try:
                frame = (
                    command_frame(out, self._arm)
                    if isinstance(out, BoardCommandOut)
                    else magnet_frame(out)
                )
            except PayloadCtrlError as exc:  # the core checked; this is the last line of defence
                log.error("board command %d not sent: %s", out.seq, exc)
                return
            # the link records what the UART took (on_bytes_out), pings and re-sends included
            if self.board.send(frame, now):
                # Let the kernel's tty worker (and a reader woken on this CPU) run before the
                # answers are encoded: otherwise the frame sits in the tty buffer until this
                # pass ends (measured: ~60 us of the datagram-to-UART latency).
                os.sched_yield()
            return
        if isinstance(out, StatusText):
            log.log(_LEVEL_OF_SEVERITY.get(out.severity, logging.INFO), "%s", out.text)
        if isinstance(out, _FROM_CORE_TO_COMPONENT):
            self._component(now, out)

    # ------------------------------------------------------------------ housekeeping

    def _on_config_change(self, old: Config, new: Config) -> None:
        """A parameter was set: the core takes the new arm, region, gates and filter tuning at
        once; the links' settings (``[mavlink]``, ``[board]``, ``[log]``) act at the next start."""
        self.config = new
        self.core.reconfigure(controller_settings(running_config(self._start_config, new)))
        self._arm = self.core.settings.arm
        log_change(old, new, self.params.path)


def _open_recorder(stem: Path, flush_interval_s: float, clock: Callable[[], float]) -> Recorder:
    """The recording at ``stem``, its flushes paced by ``clock`` (monotonic); a directory that
    cannot be written is a clear start error."""
    try:
        return Recorder(stem, flush_interval_s, clock)
    except OSError as err:
        raise ConfigError(
            f"recording {stem}.tlog: cannot write ({err.strerror or err}); give --log another"
            " place, or --log '' for none"
        ) from None


def _board_commands_first(out: OutputEvent) -> bool:
    """Sort key putting board commands first (the sort is stable: the rest keep their order)."""
    return not isinstance(out, BoardCommandOut | MagnetCommandOut)


_LEVEL_OF_SEVERITY = {
    Severity.EMERGENCY: logging.CRITICAL,
    Severity.ALERT: logging.CRITICAL,
    Severity.CRITICAL: logging.CRITICAL,
    Severity.ERROR: logging.ERROR,
    Severity.WARNING: logging.WARNING,
    Severity.NOTICE: logging.INFO,
    Severity.INFO: logging.INFO,
    Severity.DEBUG: logging.DEBUG,
}
"""The log level each STATUSTEXT severity is logged at."""
