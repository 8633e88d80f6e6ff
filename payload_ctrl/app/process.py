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
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from payload_ctrl.app.logs import GrowthThrottle
from payload_ctrl.app.recording import (
    FROM_BOARD,
    TO_BOARD,
    Recorder,
    boot_id,
    split_mavlink,
    to_us,
)
from payload_ctrl.app.snapshot import arm_status_snapshot
from payload_ctrl.app.wiring import (
    acts_at_once,
    board_link,
    component_config,
    controller_settings,
    running_config,
    signing_config,
)
from payload_ctrl.board.convert import command_frame, magnet_frame, report_event, status_event
from payload_ctrl.board.link import LinkCounters
from payload_ctrl.board.protocol import Command, DecoderCounters, Report, StatusReport
from payload_ctrl.config import Config, config_items
from payload_ctrl.config.params import ParamTable
from payload_ctrl.core.controller import Controller, board_fault
from payload_ctrl.core.events import (
    ArmState,
    AttitudeSample,
    BoardCommandOut,
    InputEvent,
    MagnetCommandOut,
    MagnetState,
    OutputEvent,
    RequestState,
    RequestUpdate,
    StatusText,
    TargetRefused,
    TargetUpdate,
    Tick,
    VehiclePosition,
)
from payload_ctrl.errors import ConfigError, PayloadCtrlError
from payload_ctrl.mavlink.adapter import MavlinkCodec
from payload_ctrl.mavlink.component import MavlinkComponent
from payload_ctrl.mavlink.component_config import (
    ComponentInput,
    ComponentOutput,
    CoreRequest,
)
from payload_ctrl.mavlink.drop_report import MavlinkDrops
from payload_ctrl.mavlink.ids import Severity
from payload_ctrl.mavlink.messages import HeartbeatOut, MavlinkOut, SysidChanged
from payload_ctrl.mavlink.signing import store_timestamp
from payload_ctrl.mavlink.transport import MavlinkTransport
from payload_ctrl.mavlink.udp_server import PeerTable

log = logging.getLogger("payload_ctrl")

SNAPSHOT_PERIOD_S = 0.1
"""How often the core's status is handed to the MAVLink component (its status rate is 10 Hz)."""
MAX_WAIT_S = 0.05
"""Longest sleep of the loop; it wakes sooner for data and for the next timer that is due."""
SIGNING_PERSIST_PERIOD_S = 10.0
MAX_READS_PER_STEP = 64
"""Datagrams (or stream chunks) taken from the MAVLink link in one pass of the loop."""
DROP_LOG_PERIOD_S = 5.0
"""Board-link and MAVLink drops are logged when they grow, at most this often (s), and once more
at exit."""
WALL_STEP_S = 1.0
"""A change of the wall clock against the monotonic one of more than this (s) is a step (NTP, a
GPS fix, ``date``): logged and marked in the recording (both clocks slew alike, so nothing else
moves them apart)."""

_TO_CORE = AttitudeSample | VehiclePosition | TargetUpdate | CoreRequest
_FROM_CORE_TO_COMPONENT = (RequestUpdate, StatusText, TargetRefused)


class AnchoredClock:
    """Monotonic time on the Unix time scale, in whole microseconds (s): the wall clock's reading
    at the start plus the monotonic clock's advance since, each reading later than the last.

    The loop's ``now`` is then, to a few microseconds, the recording's time stamp and the Unix
    time of the start plus the time since (docs/replay.md); a wall clock stepped later moves
    neither.
    """

    def __init__(
        self,
        wall: Callable[[], float] = time.time,
        monotonic_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self._monotonic_ns = monotonic_ns
        self._base_us = to_us(wall()) - monotonic_ns() // 1000
        self._last_us = 0

    def __call__(self) -> float:
        us = max(self._base_us + self._monotonic_ns() // 1000, self._last_us + 1)
        self._last_us = us
        return us / 1e6


class MavlinkPort(Protocol):
    """What the loop needs of a MAVLink transport (``MavlinkTransport``, or a log player)."""

    is_datagram: bool

    def fileno(self) -> int | None: ...
    def recv(self) -> bytes: ...
    def send(self, packet: bytes) -> None: ...
    def close(self) -> None: ...


class BoardPort(Protocol):
    """What the loop needs of the board link (``BoardLink``, or a log player)."""

    on_bytes_in: Callable[[bytes], None] | None
    """Called with every chunk read from the UART, as read (the recording hooks in here)."""
    on_bytes_out: Callable[[bytes], None] | None
    """Called with every chunk the UART took, as written (the recording hooks in here)."""

    @property
    def counters(self) -> LinkCounters: ...
    @property
    def drops(self) -> DecoderCounters: ...
    def fileno(self) -> int | None: ...
    def next_deadline(self, now: float) -> float: ...
    def wants_write(self) -> bool: ...
    def poll(self, now: float) -> list[Report]: ...
    def send(self, command: Command, now: float) -> bool: ...
    def close(self) -> None: ...


@dataclass(frozen=True, slots=True)
class Endpoints:
    """Where the process talks: MAVLink connection string, board serial URL, recording stem."""

    mavlink_url: str
    board_url: str
    log_stem: Path | None = None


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
        self._wall = wall
        self._pass_s = to_us(clock()) / 1e6
        """The current (or last) pass's time: what the recording stamps."""
        self._wall_skew_s = wall() - clock()
        """The wall clock's offset from the loop's clock (s), as last seen."""
        self._handled = 0
        """Handlers run (``_guarded``): a pass that ran one handled something."""
        self.config = config
        self._start_config = config
        self.core = Controller(controller_settings(config))
        self.params = ParamTable(
            config, config_path, on_change=self._on_config_change, guard=self._change_refusal
        )
        ids = component_config(config)
        self.component = MavlinkComponent(ids, self.params)
        key = config.mavlink.signing_key_file
        self._key_path = Path(key) if key else None
        signing = signing_config(config, wall()) if self._key_path is not None else None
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
        self._next_signing_persist_s = -math.inf
        self._last_states: tuple[ArmState, MagnetState] | None = None
        self._board_drops_log = GrowthThrottle(DROP_LOG_PERIOD_S)
        self._mavlink_drops_log = GrowthThrottle(DROP_LOG_PERIOD_S)
        peers = getattr(self.transport, "peer_table", None)  # udpin's (a log player has none)
        self._peers = peers if isinstance(peers, PeerTable) else None
        self.mavlink_drops = MavlinkDrops(
            self.codec.counters,
            self.component.counters,
            self._peers,
            self.codec.replay_guard,
        )
        """Every MAVLink-side counter of what was dropped or left alone (logged as it grows)."""
        self._mavlink_refusals_logged = self.mavlink_drops.refusals()
        self.first_heartbeat_s: float | None = None
        self.started_s = self._pass_s
        self.unrecorded_bytes = 0
        self.unrecorded_board_bytes = 0
        """UART bytes the recording failed to take (each failure logged)."""
        self.internal_errors = 0
        """Unexpected exceptions caught by the loop (each logged with its traceback)."""
        self.statuses_superseded = 0
        """Board STATUSes not fed to the core because a later one came in the same read."""
        self.save_failures = 0
        """Signing timestamps that could not be written (the recording counts its own)."""
        self._not_saving: dict[str, str] = {}
        """What cannot be saved now -> why (said once when it starts, logged when it ends)."""
        self._recording_losses = 0
        self._last_recording_loss_s = -math.inf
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
                for report in self._latest_reports(reports):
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
            self._log_state_changes()
            self._log_board_drops(now)
            self._log_mavlink_drops(now)
            self._guarded(self._check_recording, now, None)
            self._check_wall_clock(now)
        if self._key_path is not None and now >= self._next_signing_persist_s:
            self._next_signing_persist_s = now + SIGNING_PERSIST_PERIOD_S
            self._guarded(self._store_signing_timestamp, now, None)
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
        self._log_board_drops(math.inf)
        self._log_mavlink_drops(math.inf)
        c = self.board.counters
        log.info(
            "board link: %d statuses, %d commands sent, %d not sent (port closed), %d pings, "
            "%d opens, %d timeouts, %d board resets; %d MAVLink bytes not recorded",
            c.statuses,
            c.commands_sent,
            c.not_sent,
            c.pings_sent,
            c.opens,
            c.timeouts,
            c.board_resets,
            self.unrecorded_bytes,
        )
        if self._key_path is not None:
            self._guarded(self._store_signing_timestamp, self._clock(), None)
        self.board.close()
        self.transport.close()
        if self.recorder is not None:
            self.recorder.close(self._pass_s)
            if self.recorder.lost_writes or self.save_failures:
                log.warning(
                    "not saved: %d recording writes (%s), %d signing timestamps",
                    self.recorder.lost_writes,
                    self.recorder.error or "-",
                    self.save_failures,
                )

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

    def _latest_reports(self, reports: list[Report]) -> list[Report]:
        """``reports`` without the STATUSes a later STATUS of the same read supersedes.

        Reports read together arrive at one ``now``: after a gap in the loop a read can hold
        seconds of STATUS, and feeding the old ones as fresh would let the core judge a move
        late (timed out) before it sees the STATUS that says it arrived. Refusals all stay, in
        order, and so does a STATUS reporting a servo fault (a fault is never lost, and it fails
        the request whatever came after); the superseded statuses are counted (and recorded in
        the .board file as read).
        """
        last = -1
        for i, report in enumerate(reports):
            if isinstance(report, StatusReport):
                last = i
        kept = [
            r
            for i, r in enumerate(reports)
            if i == last
            or not isinstance(r, StatusReport)
            or board_fault(status_event(r, self._arm))
        ]
        self.statuses_superseded += len(reports) - len(kept)
        return kept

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

    def _change_refusal(self, old: Config, new: Config) -> str:
        """Why a valid parameter change may not be made now ("" : it may).

        A change whose settings the core or the MAVLink component would refuse (now or at the
        next start) is refused, so a saved file always starts. The arm (geometry, limits,
        calibration, park pose), the work region and the mount change only while the arm is at
        rest with nothing running, so a change never moves a joint and no goal on its way was
        computed with the old numbers.
        """
        try:  # what this process and the next start build of it must build
            controller_settings(new)
            controller_settings(running_config(self._start_config, new))
            component_config(new)
        except PayloadCtrlError as err:
            return str(err)
        if (old.arm, old.region, old.mount) == (new.arm, new.region, new.mount):
            return ""
        why = self.core.calibration_refusal()
        return f"not at rest: {why}" if why else ""

    def _on_config_change(self, old: Config, new: Config) -> None:
        """A parameter was set: the core takes the new arm, region, gates and filter tuning at
        once; the links' settings (``[mavlink]``, ``[board]``, ``[log]``) act at the next start."""
        self.config = new
        self.core.reconfigure(controller_settings(running_config(self._start_config, new)))
        self._arm = self.core.settings.arm
        was = config_items(old)
        changes = ", ".join(
            f"{key} {was[key]!r} -> {value!r}"
            + ("" if acts_at_once(key) else " (acts at the next start)")
            for key, value in config_items(new).items()
            if was.get(key) != value
        )
        path = self.params.path
        if path is not None:
            log.info("parameter change %s; saved to %s", changes, path)
        else:
            log.info("parameter change %s; not saved (no --config file): lasts until exit", changes)

    def _store_signing_timestamp(self, now: float, _item: None) -> None:
        """Persist the signing timestamp; a disk that refuses is said, counted, and survived."""
        assert self._key_path is not None
        try:
            store_timestamp(self._key_path, self.codec.signing_timestamp)
        except OSError as err:
            self.save_failures += 1
            self._not_saved(now, "signing timestamp", err.strerror or str(err))
        else:
            self._saved_again("signing timestamp")

    def _check_recording(self, now: float, _item: None) -> None:
        """Flush the recording when due (a quiet link writes nothing that would); say when it
        starts failing (disk full, read-only) and when it recovers."""
        recorder = self.recorder
        if recorder is None:
            return
        recorder.flush_if_due()
        if recorder.lost_writes != self._recording_losses:
            self._recording_losses = recorder.lost_writes
            self._last_recording_loss_s = now
            self._not_saved(now, "recording", recorder.error)
        elif now - self._last_recording_loss_s > DROP_LOG_PERIOD_S:
            self._saved_again("recording")  # flushed for a while without a failure

    def _check_wall_clock(self, now: float) -> None:
        """Say (and mark in the recording) that the wall clock stepped; nothing else follows it
        (the two clocks read together: the pass's own time would count its work as a step)."""
        skew = self._wall() - self._clock()
        step = skew - self._wall_skew_s
        if abs(step) <= WALL_STEP_S:
            return
        self._wall_skew_s = skew
        log.warning(
            "the wall clock stepped %+.3f s; the loop and the recording's times keep the"
            " monotonic clock",
            step,
        )
        if self.recorder is not None:
            self.recorder.mark_wall_step(now, step)

    def _not_saved(self, now: float, what: str, reason: str) -> None:
        """Say once, in the log and by STATUSTEXT, that ``what`` cannot be saved and why."""
        if self._not_saving.get(what) == reason:
            return
        self._not_saving[what] = reason
        log.error("%s not saved: %s (the controller goes on)", what, reason)
        self._component(now, StatusText(_MAV_SEVERITY_ERROR, f"{what} not saved: {reason}"))

    def _saved_again(self, what: str) -> None:
        if self._not_saving.pop(what, None) is not None:
            log.warning("%s saved again", what)

    def _log_board_drops(self, now: float) -> None:
        """Say what the board link's decoder dropped, when it grew (at most every period)."""
        d = self.board.drops
        if not self._board_drops_log.due(now, (d.dropped, d.garbage_bytes)):
            return
        log.warning(
            "board link dropped %d frames (%d bad checksum, %d unknown id, %d bad length, "
            "%d bad value) and %d garbage bytes",
            d.dropped,
            d.bad_checksum,
            d.unknown_id,
            d.bad_length,
            d.bad_value,
            d.garbage_bytes,
        )

    def _log_mavlink_drops(self, now: float) -> None:
        """Say what the MAVLink side dropped or left alone, when it grew (at most every period):
        a warning when a refusal or a loss grew, else information."""
        drops = self.mavlink_drops
        refusals = drops.refusals()
        if not self._mavlink_drops_log.due(now, (*refusals, *drops.others())):
            return
        grew = refusals != self._mavlink_refusals_logged
        self._mavlink_refusals_logged = refusals
        log.log(logging.WARNING if grew else logging.INFO, "%s", drops.line())

    def _log_state_changes(self) -> None:
        states = (self.core.arm_state, self.core.magnet_state)
        if states != self._last_states:
            self._last_states = states
            log.info("arm %s, magnet %s", states[0].name, states[1].name)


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


_MAV_SEVERITY_ERROR = Severity.ERROR

_LEVEL_OF_SEVERITY = {
    0: logging.CRITICAL,
    1: logging.CRITICAL,
    2: logging.CRITICAL,
    3: logging.ERROR,
    4: logging.WARNING,
    5: logging.INFO,
    6: logging.INFO,
    7: logging.DEBUG,
}
