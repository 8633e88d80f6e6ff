"""The controller core: ``step(now, event) -> outputs``. No clock reads, no I/O, no randomness.

One instance owns the arm's state. Every input (attitude, position, requests, streamed targets,
board status and refusals, timer ticks) goes through ``step`` with the companion's monotonic time
``now`` (s); what comes back is board commands, request progress, refusals and events for
people. The same event sequence always gives the same outputs, so live runs, tests and log
replay share this code.

State machines (docs/controller.md):

- arm: BOOTING until the first board status; then PARKED / IDLE / MOVING / HOLDING, all derived
  from the board's reported joints, never from what was asked; FAULT while the board is lost or a
  servo reports an error.
- magnet: exactly what the board reports (UNKNOWN before the first status).
- a request (move, park, magnet, stop) is IN_PROGRESS until the measured state reaches the goal,
  then DONE; FAILED on timeout, board refusal, board loss or a stop.

Safety: every goal is checked against the travel limits and the work region, and so is the
joint-space path to it; a magnet action is sent only for an explicit request (a move with a
magnet action, or a magnet request), never because something failed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from enum import Enum

from payload_ctrl.board.protocol import StatusFlags
from payload_ctrl.core.decision import choice_refusal, decide_move, tilt_refusal
from payload_ctrl.core.events import (
    ArmState,
    AttitudeSample,
    BoardCommandOut,
    BoardIdentity,
    BoardRefusal,
    BoardStatus,
    ControlRequest,
    InputEvent,
    MagnetAction,
    MagnetCommandOut,
    MagnetRequest,
    MagnetState,
    MoveRequest,
    OutputEvent,
    ParkRequest,
    Refusal,
    RequestState,
    RequestUpdate,
    StatusText,
    StopRequest,
    TargetFrame,
    TargetRefused,
    TargetUpdate,
    Tick,
    VehiclePosition,
)
from payload_ctrl.core.identity import IdentityTrust, firmware_text
from payload_ctrl.core.intercept import earliest_meeting
from payload_ctrl.core.scheduler import BoardScheduler
from payload_ctrl.core.settings import ControllerSettings
from payload_ctrl.core.targets import level_target_to_arm, ned_target_to_arm
from payload_ctrl.errors import InvalidInputError
from payload_ctrl.estimation.attitude import AttitudeEstimate, AttitudeFilter
from payload_ctrl.estimation.clock import VehicleClock
from payload_ctrl.estimation.target_track import TargetTracker
from payload_ctrl.kinematics import Choice, choose_solution, forward, gravity_in_arm
from payload_ctrl.kinematics.arm import TICK_RAD, ArmModel
from payload_ctrl.kinematics.frames import LEVEL_GRAVITY
from payload_ctrl.kinematics.path import path_violation, safe_part_of_line, synchronised_speeds
from payload_ctrl.mavlink.ids import Severity

Vec3 = tuple[float, float, float]

SEVERITY_CRITICAL = Severity.CRITICAL
SEVERITY_ERROR = Severity.ERROR
SEVERITY_WARNING = Severity.WARNING
SEVERITY_NOTICE = Severity.NOTICE
SEVERITY_INFO = Severity.INFO

SEQ_MODULO = 0xFFFF
"""Command sequence numbers run 0..0xFFFE (0xFFFF means none on the board protocol)."""
NO_SEQ = 0xFFFF
"""STATUS ``last_seq`` of a board that has taken no command since it booted."""
HOLD_OWNER = -1
STOP_OWNER = -2
"""Owners of board commands that no request id names: the hold, and a stop."""

_MAGNET_GOAL = {MagnetAction.GRAB: MagnetState.ON, MagnetAction.RELEASE: MagnetState.OFF}
_MAGNET_BUSY = frozenset({MagnetState.MAGNETISING, MagnetState.DEMAGNETISING})

_PARKING = int(StatusFlags.PARKING)
_SERVO_TIMEOUT = int(StatusFlags.SERVO_TIMEOUT)
_SERVO_SHUTDOWN = int(StatusFlags.SERVO_SHUTDOWN)
_MAGNET_PENDING = int(StatusFlags.MAGNET_PENDING)
"""STATUS flag bits as plain ints (``int & IntFlag`` runs the enum's Python-level ``__rand__``)."""


def board_fault(board: BoardStatus) -> str:
    """Why the board's own report is a fault (servo errors, a servo silent), or '' if none."""
    e1, e2, e3 = board.servo_errors
    if e1 or e2 or e3:
        return f"servo errors {list(board.servo_errors)}"
    if board.flags & _SERVO_SHUTDOWN:
        return "a servo's alarm shutdown left it without torque"
    q1, q2, q3 = board.joints_rad
    finite = math.isfinite
    if board.flags & _SERVO_TIMEOUT or not (finite(q1) and finite(q2) and finite(q3)):
        return "a servo does not answer"
    return ""


class RefusedError(Exception):
    """Internal: a request or target cannot be served; carries the refusal and a reason."""

    def __init__(self, refusal: Refusal, text: str) -> None:
        super().__init__(text)
        self.refusal = refusal
        self.text = text


class Phase(Enum):
    """Where a running action is."""

    MOVING = "moving"
    ON_TARGET = "on target"
    """A grab during an intercept: waiting for the arm to be on the target before magnetising."""
    MAGNET = "magnet"


GRAB_ON_TARGET_M = 0.012
"""A grab during an intercept magnetises once the magnet is this close (m) to its goal."""
GRAB_ON_AHEAD_S = 1.0
"""A grab during an intercept starts only when the target is predicted to stay within reach this
long (s): the board reports the magnet ON about 1 s after the command (the EPM's 0.75 s cycle)."""
GRAB_MISSED_M = 0.012
"""A grab aimed at a tracked target fails (MISSED) when the magnet comes on farther than this (m)
from it: the magnet is on, holding nothing, and only an explicit release turns it off. The same
tolerance as ``GRAB_ON_TARGET_M``: the estimate of where the object is errs by about 5 mm (p95
in the capture bench), so this stays below a 15 mm capture radius."""
GRAB_ON_TARGET_WAIT_S = 4.5
"""How long a grab during an intercept waits for the arm to be on the target (s), within the
5 s PX4 holds a mission's DO_GRIPPER for its ACK (MIS_PD_TO); then the grab fails."""


@dataclass(slots=True)
class _Action:
    """A running request: a move (with waypoints), a park, or a magnet change."""

    request_id: int
    kind: str
    waypoints: list[Vec3]
    magnet: MagnetAction
    hold: tuple[TargetFrame, Vec3] | None
    phase: Phase
    started_s: float
    deadline_s: float
    seq: int = -1
    start_q: Vec3 = (0.0, 0.0, 0.0)
    reported_decile: int = -1
    aimed: bool = False
    """A grab magnetised on a tracked target: judged against it when the magnet is on."""
    magnet_wait_until_s: float = math.inf
    """While the board holds the magnet action for the EPM's duty budget, its deadline moves on,
    up to this (set when that wait is first seen)."""


@dataclass(slots=True)
class _Unacked:
    """The last command released to the board, until a STATUS shows it taken (``last_seq``)."""

    command: BoardCommandOut | MagnetCommandOut
    owner: int
    """The request id that wanted it, or HOLD_OWNER / STOP_OWNER."""
    sent_s: float
    resends: int = 0


@dataclass(slots=True)
class _Hold:
    """Keep the magnet on a point fixed in ``frame`` (LEVEL or LOCAL_NED), or intercept a track."""

    frame: TargetFrame
    point: Vec3
    intercept: bool = False
    frozen_reason: str = ""


@dataclass(frozen=True, slots=True)
class ControllerStatus:
    """A snapshot of the core's state for status messages (SI units; NaN for unknown)."""

    arm_state: ArmState
    magnet: MagnetState
    measured_q: Vec3
    goal_q: Vec3
    end_effector_m: Vec3
    phi_c_rad: float
    holding: bool
    intercepting: bool
    hold_frozen: bool
    grab_missed: bool
    attitude_fresh: bool
    attitude_age_s: float
    position_fresh: bool
    tilt_rad: float
    roll_rad: float
    pitch_rad: float
    board_alive: bool
    board_age_s: float
    board_boot_count: int
    servo_errors: tuple[int, int, int]
    active_request: int
    refusals: dict[Refusal, int]
    board_refusals: int
    servo_error_onsets: int
    """Times a servo began reporting an error (each servo counted from no error to error)."""
    commands_sent: int
    commands_replaced: int
    commands_resent: int
    attitude_accepted: int
    attitude_dropped: int
    targets_dropped: int


@dataclass(slots=True)
class _Counters:
    refusals: dict[Refusal, int] = field(default_factory=lambda: dict.fromkeys(Refusal, 0))
    board_refusals: int = 0
    servo_error_onsets: int = 0
    resent: int = 0


_NAN3: Vec3 = (math.nan, math.nan, math.nan)
IDLE_WAKEUP_S = 1.0
"""With nothing timed pending, the core still wants a tick this often (s)."""
_AFTER = 1e-6
"""Timeouts fire when strictly exceeded: wake just after them."""


class Controller:
    """The sans-I/O controller core.

    Parameters
    ----------
    settings:
        Arm, region, mount, gates, rates and timeouts.
    """

    def __init__(self, settings: ControllerSettings | None = None) -> None:
        self.settings = settings if settings is not None else ControllerSettings()
        s = self.settings
        self._filter = AttitudeFilter(s.attitude_filter)
        self._clock = VehicleClock()
        self._tracker = TargetTracker(s.target_track)
        self._scheduler = BoardScheduler(s.command_frame_bytes, s.baud)
        self._wire_settings = (s.command_frame_bytes, s.baud)
        self._hold_period_s = 1.0 / s.hold_rate_hz
        self._attitude_arrival_s = -math.inf
        self._position: VehiclePosition | None = None
        self._position_arrival_s = -math.inf
        self._board: BoardStatus | None = None
        self._board_arrival_s = -math.inf
        self._board_lost = False
        joints = s.arm.joints
        self._identity = IdentityTrust(
            (joints[0].servo_id, joints[1].servo_id, joints[2].servo_id),
            s.allow_firmware_without_info,
        )
        """Whether the board's INFO confirms its servos are the arm's (fails closed)."""
        self._goal_q: Vec3 | None = None
        self._grab_missed = False
        """The magnet is on from a grab that missed its target (holding nothing): another grab
        would be a no-op reported done, so it is refused until the magnet is seen off."""
        self._resolved_ok = False
        """Whether the latest re-solve of a hold or intercept found a goal (not refused)."""
        self._seq = 0
        self._owners: dict[int, int] = {}
        """Who wanted each command still in the scheduler, by seq."""
        self._unacked: _Unacked | None = None
        self._action: _Action | None = None
        self._hold: _Hold | None = None
        self._target_arrival_s = -math.inf
        self._next_resolve_s = -math.inf
        self._counters = _Counters()
        self._last_now = -math.inf
        self.clock_steps_back = 0
        """Steps whose ``now`` was earlier than a previous one (taken as no time passing)."""
        self._handlers: dict[type, Callable[[float, object, list[OutputEvent]], None]] = {
            AttitudeSample: self._on_attitude,  # type: ignore[dict-item]
            VehiclePosition: self._on_position,  # type: ignore[dict-item]
            BoardStatus: self._on_board_status,  # type: ignore[dict-item]
            BoardRefusal: self._on_board_refusal,  # type: ignore[dict-item]
            BoardIdentity: self._on_board_identity,  # type: ignore[dict-item]
            MoveRequest: self._on_move,  # type: ignore[dict-item]
            ParkRequest: self._on_park,  # type: ignore[dict-item]
            MagnetRequest: self._on_magnet,  # type: ignore[dict-item]
            StopRequest: self._on_stop,  # type: ignore[dict-item]
            TargetUpdate: self._on_target,  # type: ignore[dict-item]
            ControlRequest: self._on_ignored,
            Tick: self._on_ignored,
        }

    def calibration_refusal(self) -> str:
        """Why the arm, its calibration, the region or the mount may not change now ("": may).

        They change only while the arm is settled: no request running, no hold or intercept,
        no command waiting for the wire, no joint moving (as the board last said). A change then
        moves nothing, and no goal in flight was computed with the old calibration.
        """
        if self._action is not None:
            return f"request {self._action.request_id} running"
        if self._hold is not None:
            return "intercepting" if self._hold.intercept else "holding a point"
        if self._scheduler.pending is not None or self._scheduler.pending_magnet is not None:
            return "a board command is waiting"
        if self._board is not None and any(self._board.moving):
            return "a joint is moving"
        return ""

    def reconfigure(self, settings: ControllerSettings) -> None:
        """Take new settings (a parameter changed); the state (filter, goal, hold) is kept.

        The next request is checked against the new arm, region and gates; a pending command
        keeps its place in the new scheduler; the next attitude sample is filtered with the new
        tuning, from the estimate so far. A new calibration re-reads the last measured joints
        and the goal as the board holds them, in servo ticks: the status shows both under the
        calibration in force (the caller changes it only when :meth:`calibration_refusal`
        allows, so nothing moves).
        """
        old = self._scheduler
        old_arm = self.settings.arm
        self.settings = settings
        if _tick_mapping(settings.arm) != _tick_mapping(old_arm):
            if self._goal_q is not None:
                self._goal_q = _recalibrated(self._goal_q, old_arm, settings.arm)
            board = self._board
            if board is not None:
                joints = _recalibrated(board.joints_rad, old_arm, settings.arm)
                self._board = replace(board, joints_rad=joints)
        if settings.attitude_filter != self._filter.config:
            self._filter.retune(settings.attitude_filter)
        self._hold_period_s = 1.0 / settings.hold_rate_hz
        if (settings.command_frame_bytes, settings.baud) != (
            self._wire_settings[0],
            self._wire_settings[1],
        ):
            self._scheduler = BoardScheduler(settings.command_frame_bytes, settings.baud)
            if old.pending is not None:
                self._scheduler.submit(old.pending)
            if old.pending_magnet is not None:
                self._scheduler.submit_magnet(old.pending_magnet)
        self._wire_settings = (settings.command_frame_bytes, settings.baud)

    # ------------------------------------------------------------------ the one entry point

    def step(self, now: float, event: InputEvent) -> list[OutputEvent]:
        """Take one event at companion time ``now`` (s); return what must happen because of it.

        Raises nothing for bad input: refusals come back as outputs.
        """
        if now < self._last_now:  # a clock stepping back: no time passes (staleness holds)
            self.clock_steps_back += 1
            now = self._last_now
        self._last_now = now
        out: list[OutputEvent] = []
        handler = self._handlers.get(type(event))
        if handler is None:
            out.append(StatusText(SEVERITY_WARNING, f"unknown event {type(event).__name__}"))
        else:
            handler(now, event, out)
        self._periodic(now, out)
        return out

    def next_wakeup_s(self, now: float) -> float:
        """When (companion time, s) the core next has timed work: ``step(t, Tick())`` then.

        The earliest of: the board-status timeout, the running action's deadline, the pending
        command's wire slot, the next hold re-solve and the intercept's target timeout; at most
        ``IDLE_WAKEUP_S`` ahead. It may lie in the past: the work is due now.
        """
        s = self.settings
        due = now + IDLE_WAKEUP_S
        if self._board is not None and not self._board_lost:
            due = min(due, self._board_arrival_s + s.board_timeout_s + _AFTER)
        if self._action is not None:
            due = min(due, self._action.deadline_s + _AFTER)
        pending = self._scheduler.next_due_s()
        if pending is not None:
            due = min(due, pending)
        hold = self._hold
        if hold is not None:
            due = min(due, self._next_resolve_s)
            if hold.intercept:
                due = min(due, self._target_arrival_s + s.target_timeout_s + _AFTER)
        return due

    # ------------------------------------------------------------------ status

    @property
    def arm_state(self) -> ArmState:
        """The arm state machine's state (derived, never stored)."""
        board = self._board
        if board is None:
            return ArmState.BOOTING
        if self._board_lost or (self._board_fault(board) and not self._identity.waiting):
            return ArmState.FAULT
        if board.flags & _PARKING or self._identity.waiting:
            return ArmState.BOOTING
        if self._action is not None and self._action.phase is Phase.MOVING:
            return ArmState.MOVING
        if self._hold is not None:
            return ArmState.HOLDING
        if self._near(board.joints_rad, self.settings.arm.park_rad) and not any(board.moving):
            return ArmState.PARKED
        return ArmState.MOVING if any(board.moving) else ArmState.IDLE

    @property
    def magnet_state(self) -> MagnetState:
        """The magnet as the board last reported it."""
        return MagnetState.UNKNOWN if self._board is None else self._board.magnet

    def status(self, now: float) -> ControllerStatus:
        """A snapshot for status messages."""
        board = self._board
        measured = board.joints_rad if board is not None else _NAN3
        estimate = self._attitude_now(now)
        gravity = (
            gravity_in_arm(estimate.roll, estimate.pitch, self.settings.mount)
            if estimate is not None
            else LEVEL_GRAVITY
        )
        if board is not None:
            ee = forward(self.settings.arm, measured).end_effector
            t1, t2, t3 = measured
            c23 = math.cos(t2 + t3)
            u = (math.cos(t1) * c23, math.sin(t1) * c23, math.sin(t2 + t3))
            dot = sum(a * b for a, b in zip(u, gravity, strict=True))
            phi_c = math.acos(max(-1.0, min(1.0, dot)))
        else:
            ee, phi_c = _NAN3, math.nan
        att_counters = self._filter.counters()
        sched = self._scheduler.counters()
        hold = self._hold
        return ControllerStatus(
            arm_state=self.arm_state,
            magnet=self.magnet_state,
            measured_q=measured,
            goal_q=self._goal_q if self._goal_q is not None else _NAN3,
            end_effector_m=ee,
            phi_c_rad=phi_c,
            holding=hold is not None and not hold.intercept,
            intercepting=hold is not None and hold.intercept,
            hold_frozen=hold is not None and bool(hold.frozen_reason),
            grab_missed=self._grab_missed,
            attitude_fresh=estimate is not None,
            attitude_age_s=now - self._attitude_arrival_s,
            position_fresh=now - self._position_arrival_s <= self.settings.position_stale_s,
            tilt_rad=estimate.tilt_rad if estimate is not None else math.nan,
            roll_rad=estimate.roll if estimate is not None else math.nan,
            pitch_rad=estimate.pitch if estimate is not None else math.nan,
            board_alive=board is not None and not self._board_lost,
            board_age_s=now - self._board_arrival_s,
            board_boot_count=board.boot_count if board is not None else -1,
            servo_errors=board.servo_errors if board is not None else (0, 0, 0),
            active_request=self._action.request_id if self._action is not None else -1,
            refusals=dict(self._counters.refusals),
            board_refusals=self._counters.board_refusals,
            servo_error_onsets=self._counters.servo_error_onsets,
            commands_sent=sched.sent,
            commands_replaced=sched.replaced,
            commands_resent=self._counters.resent,
            attitude_accepted=att_counters.accepted,
            attitude_dropped=att_counters.dropped,
            targets_dropped=self._tracker.counters().dropped,
        )

    # ------------------------------------------------------------------ vehicle inputs

    def _on_attitude(self, now: float, sample: AttitudeSample, out: list[OutputEvent]) -> None:
        verdict = self._filter.update(sample)
        if verdict.accepted:
            self._clock.observe(now, sample.time_boot_s)
            self._attitude_arrival_s = now
            if verdict.reset is not None and verdict.reset.value != "first_sample":
                out.append(
                    StatusText(SEVERITY_NOTICE, f"attitude filter restarted: {verdict.reset.value}")
                )

    def _on_position(self, now: float, position: VehiclePosition, out: list[OutputEvent]) -> None:
        values = (*position.position_ned_m, position.time_boot_s)
        if all(math.isfinite(v) for v in values):
            self._position = position
            self._position_arrival_s = now

    def _attitude_now(self, now: float, ahead_s: float = 0.0) -> AttitudeEstimate | None:
        """The filtered attitude predicted to ``now + ahead_s``; None when stale or absent."""
        if now - self._attitude_arrival_s > self.settings.attitude_stale_s:
            return None
        t_vehicle = self._clock.to_vehicle(now + ahead_s)
        if t_vehicle is None:
            return None
        return self._filter.estimate_at(t_vehicle)

    # ------------------------------------------------------------------ board inputs

    def _on_board_status(self, now: float, status: BoardStatus, out: list[OutputEvent]) -> None:
        previous = self._board
        self._board = status
        self._board_arrival_s = now
        if status.magnet is not MagnetState.ON and status.magnet is not MagnetState.UNKNOWN:
            self._grab_missed = False
        if self._board_lost:
            self._board_lost = False
            out.append(StatusText(SEVERITY_NOTICE, "board status back"))
            self._relearn(status)
        self._identity.on_status(previous, status)
        before = previous.servo_errors if previous is not None else (0, 0, 0)
        self._counters.servo_error_onsets += sum(
            1 for was, now_ in zip(before, status.servo_errors, strict=True) if now_ and not was
        )
        if previous is None:
            out.append(StatusText(SEVERITY_INFO, f"board up (boot {status.boot_count})"))
            self._relearn(status)
        elif status.boot_count != previous.boot_count:
            out.append(StatusText(SEVERITY_WARNING, f"board rebooted (boot {status.boot_count})"))
            # The firmware parks at boot: the goal we knew is gone, and so is any hold.
            self._relearn(status)
            self._fail_action(out, Refusal.BOARD_FAULT, "board rebooted")
            if self._hold is not None:
                self._end_hold()
                out.append(StatusText(SEVERITY_WARNING, "hold ended: the board rebooted"))
        why = self._board_fault(status)
        if why:
            if (previous is None or self._board_fault(previous) != why) and (
                not self._identity.waiting or board_fault(status)
            ):
                out.append(StatusText(SEVERITY_ERROR, f"board fault: {why}"))
            self._fail_action(out, Refusal.BOARD_FAULT, why)
        else:
            self._advance_action(now, out)
        # after the request's own fate is known: only a live owner has anything re-sent
        self._check_taken(now, status, out)

    def _relearn(self, status: BoardStatus) -> None:
        """Start again from what the board reports: the first STATUS, after a loss or a reboot.

        Nothing computed before is sent: pending and unacknowledged commands are forgotten, the
        goal is the measured pose, and the next seq follows the board's ``last_seq`` (a board
        that took seq N from an earlier run would read a new N as a re-send).
        """
        self._scheduler.drop_pending()
        self._owners.clear()
        self._unacked = None
        self._goal_q = None
        if status.last_seq != NO_SEQ:
            self._seq = (status.last_seq + 1) % SEQ_MODULO

    def _check_taken(self, now: float, status: BoardStatus, out: list[OutputEvent]) -> None:
        """Clear the unacknowledged command the STATUS shows taken; re-send it when due and
        still wanted (its owner live and no newer command issued), with the same seq."""
        unacked = self._unacked
        if unacked is None:
            return
        command = unacked.command
        if status.last_seq == command.seq:
            self._unacked = None
            return
        if now - unacked.sent_s < self.settings.resend_after_s:
            return
        if not self._still_wanted(unacked):
            self._give_up(unacked)
            return
        if unacked.resends >= self.settings.max_resends:
            self._give_up(unacked)
            out.append(
                StatusText(
                    SEVERITY_WARNING,
                    f"board did not take command {command.seq} after {unacked.resends} re-sends",
                )
            )
            return
        unacked.resends += 1
        unacked.sent_s = now  # not re-sent again before this one had its time
        self._counters.resent += 1
        self._owners[command.seq] = unacked.owner
        if isinstance(command, MagnetCommandOut):
            self._scheduler.submit_magnet(command)
        else:
            self._scheduler.submit(command)
        out.append(
            StatusText(
                SEVERITY_NOTICE,
                f"board did not take command {command.seq}: re-sent ({unacked.resends} of"
                f" {self.settings.max_resends})",
            )
        )

    def _give_up(self, unacked: _Unacked) -> None:
        """Stop tracking a command the board never took; if it was the last goal, the board
        never had that goal: the next one wanted goes out even when it is the same."""
        self._unacked = None
        command = unacked.command
        if isinstance(command, BoardCommandOut) and self._goal_q == command.joints_rad:
            self._goal_q = None

    def _still_wanted(self, unacked: _Unacked) -> bool:
        """Whether the command is the newest one issued and its owner still wants it (never while
        the board reports a fault, nor for a frozen hold: nothing new would be sent then)."""
        if (self._seq - 1) % SEQ_MODULO != unacked.command.seq:
            return False  # a newer command supersedes it
        board = self._board
        if board is None or self._board_fault(board):
            return False
        owner = unacked.owner
        if owner == HOLD_OWNER:
            return self._hold is not None and not self._hold.frozen_reason
        if owner == STOP_OWNER:
            return self._action is None and self._hold is None
        action = self._action
        return action is not None and action.request_id == owner

    def _on_board_identity(
        self, now: float, identity: BoardIdentity, out: list[OutputEvent]
    ) -> None:
        """Say what the board is when it changes; servos that are not the arm's, or not
        confirmed, are a fault (no motion)."""
        board, before = self._board, self._identity.identity
        was = self._board_fault(board) if board is not None else ""
        self._identity.on_identity(identity)
        if identity != before:
            ids = identity.servo_ids
            servos = f"; servo ids {ids[0]}, {ids[1]}, {ids[2]}" if identity.firmware else ""
            out.append(StatusText(SEVERITY_INFO, f"board {firmware_text(identity)}{servos}"))
        why = self._board_fault(board) if board is not None else self._identity.fault(None)
        if why and why != was:
            out.append(StatusText(SEVERITY_ERROR, f"board fault: {why}"))
            self._fail_action(out, Refusal.BOARD_FAULT, why)

    def _on_board_refusal(self, now: float, refusal: BoardRefusal, out: list[OutputEvent]) -> None:
        self._counters.board_refusals += 1
        if self._unacked is not None and self._unacked.command.seq == refusal.seq:
            self._unacked = None
        out.append(
            StatusText(
                SEVERITY_WARNING, f"board refused command {refusal.seq}: reason {refusal.reason}"
            )
        )
        action = self._action
        if action is not None and action.seq == refusal.seq:
            self._fail_action(
                out, Refusal.BOARD_REFUSED, f"board refused (reason {refusal.reason})"
            )

    # ------------------------------------------------------------------ requests

    def _on_move(self, now: float, req: MoveRequest, out: list[OutputEvent]) -> None:
        try:
            self._require_board()
            if req.frame not in (TargetFrame.BODY_FRD, TargetFrame.LEVEL, TargetFrame.LOCAL_NED):
                raise RefusedError(Refusal.UNKNOWN_FRAME, f"unknown frame {req.frame!r}")
            x, y, z = req.target
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
                raise RefusedError(Refusal.NOT_FINITE, f"target must be finite, got {req.target}")
            if req.hold and req.frame is TargetFrame.BODY_FRD:
                raise RefusedError(Refusal.UNKNOWN_FRAME, "hold needs a level or LOCAL_NED target")
            self._require_magnet_free(req.magnet)
            self._require_no_magnet_action_running()
            target_arm, gravity = self._to_arm(now, req.frame, req.target)
            waypoints = self._plan(target_arm, gravity)
        except RefusedError as refused:
            self._refuse(out, req.request_id, refused)
            return
        hold = (req.frame, req.target) if req.hold else None
        self._start(now, req.request_id, "move", waypoints, req.magnet, hold, out)

    def _on_park(self, now: float, req: ParkRequest, out: list[OutputEvent]) -> None:
        park = self.settings.arm.park_rad
        try:
            self._require_board()
            self._require_no_magnet_action_running()
            violation = path_violation(
                self.settings.arm, self.settings.region, self._current_q(), park
            )
            if violation is not None:
                raise RefusedError(Refusal.WORK_REGION, f"park: {violation}")
        except RefusedError as refused:
            self._refuse(out, req.request_id, refused)
            return
        self._start(now, req.request_id, "park", [park], MagnetAction.KEEP, None, out)

    def _on_magnet(self, now: float, req: MagnetRequest, out: list[OutputEvent]) -> None:
        if req.action is MagnetAction.KEEP:
            out.append(RequestUpdate(req.request_id, RequestState.DONE, text="magnet kept"))
            return
        try:
            self._require_board()
            self._require_magnet_free(req.action)
            if self._action is not None:
                raise RefusedError(Refusal.BUSY, f"request {self._action.request_id} is running")
        except RefusedError as refused:
            self._refuse(out, req.request_id, refused)
            return
        if self.magnet_state is _MAGNET_GOAL[req.action]:
            out.append(RequestUpdate(req.request_id, RequestState.DONE, progress_pct=100.0))
            return
        s = self.settings
        hold = self._hold
        # A grab in an intercept waits until the arm is on the target: magnetising early would
        # grab beside the object (a capture mission's DO_GRIPPER comes when the vehicle arrives).
        wait = req.action is MagnetAction.GRAB and hold is not None and hold.intercept
        action = _Action(
            req.request_id,
            "magnet",
            [],
            req.action,
            None,
            Phase.ON_TARGET if wait else Phase.MAGNET,
            now,
            now + (GRAB_ON_TARGET_WAIT_S if wait else s.magnet_timeout_s),
        )
        self._action = action
        if not wait:
            action.seq = self._send_magnet(req.action, req.request_id)
        out.append(RequestUpdate(req.request_id, RequestState.IN_PROGRESS, progress_pct=0.0))

    def _on_stop(self, now: float, req: StopRequest, out: list[OutputEvent]) -> None:
        self._fail_action(out, Refusal.NONE, f"stopped by request {req.request_id}")
        if self._hold is not None:
            self._end_hold()
            out.append(StatusText(SEVERITY_INFO, "hold ended by stop"))
        self._forget_frames_of(STOP_OWNER)  # an earlier stop's goal is not this one's
        board = self._board
        if board is not None and not self._board_lost and not self._board_fault(board):
            self._send(board.joints_rad, self._hold_speeds(), MagnetAction.KEEP, STOP_OWNER)
        out.append(RequestUpdate(req.request_id, RequestState.DONE, text="stopped"))

    def _on_target(self, now: float, update: TargetUpdate, out: list[OutputEvent]) -> None:
        try:
            if not all(math.isfinite(v) for v in update.target):
                raise RefusedError(Refusal.NOT_FINITE, "streamed target must be finite")
            if update.frame is TargetFrame.BODY_FRD:
                raise RefusedError(
                    Refusal.UNKNOWN_FRAME, "intercept needs a level or LOCAL_NED target"
                )
            if update.frame not in (TargetFrame.LEVEL, TargetFrame.LOCAL_NED):
                raise RefusedError(Refusal.UNKNOWN_FRAME, f"unknown frame {update.frame!r}")
            action, hold = self._action, self._hold
            tracking = hold is not None and hold.intercept and hold.frame is update.frame
            # A magnet change (the grab) does not move the arm: the intercept it happens in
            # keeps its track, or the grab would be made on a stale prediction.
            if action is not None and not (action.kind == "magnet" and tracking):
                raise RefusedError(Refusal.BUSY, f"request {action.request_id} is running")
            t = update.time_boot_s
            if not math.isfinite(t):
                t_vehicle = self._clock.to_vehicle(now)
                if t_vehicle is None:
                    raise RefusedError(Refusal.STALE_ATTITUDE, "no vehicle clock yet")
                t = t_vehicle
        except RefusedError as refused:
            self._counters.refusals[refused.refusal] += 1
            out.append(TargetRefused(refused.refusal, refused.text))
            return
        hold = self._hold
        starting = hold is None or not hold.intercept or hold.frame is not update.frame
        # A new track is tried on a fresh tracker: a refused update changes nothing at all.
        tracker = TargetTracker(self.settings.target_track) if starting else self._tracker
        verdict = tracker.update(t, update.target, update.velocity)
        if not verdict.accepted:
            self._counters.refusals[Refusal.OUT_OF_RANGE] += 1
            out.append(
                TargetRefused(Refusal.OUT_OF_RANGE, f"target update dropped: {verdict.drop}")
            )
            return
        self._target_arrival_s = now
        if starting:
            self._tracker = tracker
            self._end_hold()  # the hold it replaces wants nothing any more
            self._hold = _Hold(update.frame, update.target, intercept=True)
            self._next_resolve_s = now
            out.append(StatusText(SEVERITY_INFO, f"intercepting a {update.frame.value} target"))

    def _on_ignored(self, now: float, event: object, out: list[OutputEvent]) -> None:
        """Ticks carry no data; control is the MAVLink component's business."""

    # ------------------------------------------------------------------ helpers for requests

    def _require_board(self) -> None:
        board = self._board
        if board is None:
            raise RefusedError(Refusal.BOARD_FAULT, "no board status yet")
        if self._board_lost:
            raise RefusedError(Refusal.BOARD_FAULT, "board status lost")
        why = self._board_fault(board)
        if self._identity.waiting:
            raise RefusedError(Refusal.BUSY, why)
        if why:
            raise RefusedError(Refusal.BOARD_FAULT, why)
        if board.flags & _PARKING:
            raise RefusedError(Refusal.BUSY, "the board is parking after its boot")

    def _board_fault(self, board: BoardStatus) -> str:
        """Why the board may not be moved: its STATUS (``board_fault``), or servos not confirmed
        the arm's (before the first INFO too: then the arm is still booting)."""
        return board_fault(board) or self._identity.fault(board)

    def _require_no_magnet_action_running(self) -> None:
        """BUSY while a running request still has a magnet action to finish (or the magnet is
        changing): moving away mid-grab would tear the load off or grab nothing."""
        running = self._action
        if running is not None and running.magnet is not MagnetAction.KEEP:
            raise RefusedError(
                Refusal.BUSY, f"request {running.request_id} has a magnet action to finish"
            )
        if self.magnet_state in _MAGNET_BUSY:
            raise RefusedError(Refusal.BUSY, f"magnet is {self.magnet_state.name.lower()}")

    def _require_magnet_free(self, action: MagnetAction) -> None:
        if action is MagnetAction.KEEP:
            return
        if self.magnet_state in _MAGNET_BUSY:
            raise RefusedError(Refusal.BUSY, f"magnet is {self.magnet_state.name.lower()}")
        running = self._action
        if running is not None and running.magnet is not MagnetAction.KEEP:
            raise RefusedError(Refusal.BUSY, f"request {running.request_id} has a magnet action")
        if action is MagnetAction.GRAB and self._grab_missed:
            raise RefusedError(
                Refusal.MISSED, "the magnet is on from a missed grab: release before grabbing again"
            )

    def _to_arm(self, now: float, frame: TargetFrame, target: Vec3) -> tuple[Vec3, Vec3]:
        """The target in the arm frame and gravity there, both for when the arm will act."""
        s = self.settings
        estimate = self._attitude_now(now, s.actuation_delay_s)
        tilted = None if estimate is None else tilt_refusal(estimate.tilt_rad, s.tilt_limit_rad)
        if tilted is not None:
            raise RefusedError(Refusal.TILT_LIMIT, tilted)
        if frame is TargetFrame.BODY_FRD:
            gravity = (
                LEVEL_GRAVITY
                if estimate is None
                else gravity_in_arm(estimate.roll, estimate.pitch, s.mount)
            )
            return target, gravity
        if estimate is None:
            raise RefusedError(Refusal.STALE_ATTITUDE, "attitude stale or missing")
        return self._to_arm_with(estimate, now, frame, target)

    def _choose(self, target_arm: Vec3, gravity: Vec3) -> Choice:
        s = self.settings
        choice = choose_solution(
            s.arm, s.region, target_arm, self._current_goal(), gravity, s.phi_tie_rad
        )
        refused = choice_refusal(choice)
        if refused is not None:
            raise RefusedError(refused[0], choice.reason)
        return choice

    def _plan(self, target_arm: Vec3, gravity: Vec3) -> list[Vec3]:
        """Waypoints to the chosen pose (``decision.decide_move``: the choice, then the way)."""
        s = self.settings
        decision = decide_move(
            s.arm,
            s.region,
            target_arm,
            gravity,
            self._current_goal(),
            self._current_q(),
            s.phi_tie_rad,
        )
        if not decision.accepted:
            raise RefusedError(decision.refusal, decision.reason)
        return list(decision.waypoints)

    def _start(
        self,
        now: float,
        request_id: int,
        kind: str,
        waypoints: list[Vec3],
        magnet: MagnetAction,
        hold: tuple[TargetFrame, Vec3] | None,
        out: list[OutputEvent],
    ) -> None:
        running = self._action
        if running is not None:
            self._fail_action(out, Refusal.NONE, f"superseded by request {request_id}")
        if self._hold is not None:
            self._end_hold()
        s = self.settings
        start = self._current_q()
        travel = 0.0
        previous = start
        for q in waypoints:
            travel += s.arm.travel_time_s(previous, q)
            previous = q
        action = _Action(
            request_id,
            kind,
            waypoints,
            magnet,
            hold,
            Phase.MOVING,
            now,
            now + 1.5 * travel + s.move_timeout_margin_s,
            start_q=start,
        )
        self._action = action
        first = waypoints[0]
        action.seq = self._send(
            first, synchronised_speeds(s.arm, start, first), MagnetAction.KEEP, request_id
        )
        out.append(RequestUpdate(request_id, RequestState.IN_PROGRESS, progress_pct=0.0))
        action.reported_decile = 0

    def _refuse(self, out: list[OutputEvent], request_id: int, refused: RefusedError) -> None:
        self._counters.refusals[refused.refusal] += 1
        state = RequestState.BUSY if refused.refusal is Refusal.BUSY else RequestState.REFUSED
        out.append(RequestUpdate(request_id, state, refused.refusal, refused.text))

    def _fail_action(self, out: list[OutputEvent], refusal: Refusal, text: str) -> None:
        action = self._action
        if action is None:
            return
        self._action = None
        # what it still had waiting for the wire never goes out (a grab or release above all)
        self._forget_frames_of(action.request_id)
        if refusal is not Refusal.NONE:
            self._counters.refusals[refusal] += 1
        out.append(RequestUpdate(action.request_id, RequestState.FAILED, refusal, text))

    # ------------------------------------------------------------------ progress and periodic

    def _advance_action(self, now: float, out: list[OutputEvent]) -> None:
        action, board = self._action, self._board
        if action is None or board is None:
            return
        s = self.settings
        if action.phase is Phase.MAGNET and board.flags & _MAGNET_PENDING:
            # the board holds the action until the EPM's duty limiter allows a pulse: that wait
            # is not the magnet's own time (bounded by the longest the limiter can ask)
            if action.magnet_wait_until_s == math.inf:
                action.magnet_wait_until_s = now + s.magnet_budget_wait_s + s.magnet_timeout_s
            action.deadline_s = max(
                action.deadline_s, min(now + s.magnet_timeout_s, action.magnet_wait_until_s)
            )
        if action.phase is Phase.MOVING:
            goal = action.waypoints[0]
            if self._near(board.joints_rad, goal) and not any(board.moving):
                action.waypoints.pop(0)
                if action.waypoints:
                    nxt = action.waypoints[0]
                    action.seq = self._send(
                        nxt,
                        synchronised_speeds(s.arm, goal, nxt),
                        MagnetAction.KEEP,
                        action.request_id,
                    )
                elif action.magnet is not MagnetAction.KEEP:
                    action.phase = Phase.MAGNET
                    action.deadline_s = now + s.magnet_timeout_s
                    action.seq = self._send_magnet(action.magnet, action.request_id)
                else:
                    self._finish(now, out)
                    return
            self._report_progress(action, board, out)
        elif action.phase is Phase.ON_TARGET:
            aim = self._goal_q  # tracking: the servos keep moving, the goal with the target
            if (
                self._resolved_ok
                and aim is not None
                and self._magnet_near(board.joints_rad, aim)
                and self._target_stays_in_reach(now)
            ):
                action.phase = Phase.MAGNET
                action.aimed = True
                action.deadline_s = now + s.magnet_timeout_s
                action.seq = self._send_magnet(action.magnet, action.request_id)
        elif board.magnet is _MAGNET_GOAL[action.magnet]:
            miss = self._grab_miss_m(now, board) if action.aimed else None
            if miss is not None and miss > GRAB_MISSED_M:
                self._grab_missed = True
                self._fail_action(
                    out,
                    Refusal.MISSED,
                    f"grab missed: the magnet came on {miss * 1e3:.0f} mm from the target;"
                    " it is on: release before grabbing again",
                )
            elif action.aimed:
                self._finish(
                    now,
                    out,
                    "magnet on, not judged: the target's track or the vehicle's position was lost"
                    if miss is None
                    else f"on the target: the magnet came on {miss * 1e3:.0f} mm from it",
                )
            else:
                self._finish(now, out)

    def _grab_miss_m(self, now: float, board: BoardStatus) -> float | None:
        """How far (m) the magnet (measured joints) is from the tracked target now, or None when
        there is no target to judge by (the intercept ended, attitude or position stale)."""
        estimate = self._attitude_now(now)
        if estimate is None or not all(math.isfinite(v) for v in board.joints_rad):
            return None
        # the vehicle where it is now, not where it will be when the arm acts
        target_arm = self._tracked_in_arm(now, estimate, 0.0, -self.settings.actuation_delay_s)
        if target_arm is None:
            return None
        return math.dist(forward(self.settings.arm, board.joints_rad).end_effector, target_arm)

    def _end_hold(self) -> None:
        """End the hold (or intercept): its goals waiting for the wire or a re-send never go out."""
        self._hold = None
        self._forget_frames_of(HOLD_OWNER)

    def _forget_frames_of(self, owner: int) -> None:
        """Forget every frame ``owner`` still has waiting for the wire, and its re-send."""
        for seq in [seq for seq, o in self._owners.items() if o == owner]:
            self._scheduler.discard(seq)
            del self._owners[seq]
        if self._unacked is not None and self._unacked.owner == owner:
            self._unacked = None

    def _finish(self, now: float, out: list[OutputEvent], text: str = "") -> None:
        action = self._action
        assert action is not None
        self._action = None
        out.append(
            RequestUpdate(action.request_id, RequestState.DONE, text=text, progress_pct=100.0)
        )
        if action.hold is not None:
            frame, point = action.hold
            self._hold = _Hold(frame, point)
            self._next_resolve_s = now
            out.append(StatusText(SEVERITY_INFO, f"holding a {frame.value} point"))

    def _report_progress(self, action: _Action, board: BoardStatus, out: list[OutputEvent]) -> None:
        if not all(math.isfinite(v) for v in board.joints_rad):
            return
        final = action.waypoints[-1] if action.waypoints else board.joints_rad
        total = max(abs(a - b) for a, b in zip(action.start_q, final, strict=True)) + 1e-9
        left = max(abs(a - b) for a, b in zip(board.joints_rad, final, strict=True))
        share = 0.8 if action.magnet is not MagnetAction.KEEP else 1.0
        pct = max(0.0, min(99.0, 100.0 * share * (1.0 - left / total)))
        decile = int(pct // 10)
        if decile > action.reported_decile:
            action.reported_decile = decile
            out.append(RequestUpdate(action.request_id, RequestState.IN_PROGRESS, progress_pct=pct))

    def _periodic(self, now: float, out: list[OutputEvent]) -> None:
        s = self.settings
        if (
            self._board is not None
            and not self._board_lost
            and now - self._board_arrival_s > s.board_timeout_s
        ):
            self._board_lost = True
            dropped = self._scheduler.drop_pending()
            self._owners.clear()
            self._unacked = None
            out.append(
                StatusText(
                    SEVERITY_CRITICAL,
                    "board status lost: FAULT, nothing new is sent"
                    + (" (a pending command was dropped)" if dropped else ""),
                )
            )
            self._fail_action(out, Refusal.BOARD_FAULT, "board status lost")
        action = self._action
        if action is not None and now > action.deadline_s:
            self._fail_action(out, Refusal.TIMEOUT, f"{action.kind} not done in time")
        if self._hold is not None and now >= self._next_resolve_s:
            self._next_resolve_s = now + self._hold_period_s
            self._resolve_hold(now, out)
        if not self._board_lost:
            command = self._scheduler.poll(now)
            if command is not None:
                self._released(now, command)
                out.append(command)

    def _released(self, now: float, command: BoardCommandOut | MagnetCommandOut) -> None:
        """Track the command going out now until a STATUS shows it taken."""
        owner = self._owners.pop(command.seq, STOP_OWNER)
        # only what still waits in the scheduler keeps an owner (replaced ones never go out)
        waiting = {c.seq for c in (self._scheduler.pending, self._scheduler.pending_magnet) if c}
        if len(self._owners) > len(waiting):
            self._owners = {seq: o for seq, o in self._owners.items() if seq in waiting}
        unacked = self._unacked
        if unacked is not None and unacked.command.seq == command.seq:
            unacked.sent_s = now  # a re-send: its count goes on
        else:
            self._unacked = _Unacked(command, owner, now)

    def _resolve_hold(self, now: float, out: list[OutputEvent]) -> None:
        """Re-solve a hold or an intercept for when the command will act."""
        hold = self._hold
        assert hold is not None
        s = self.settings
        if hold.intercept and now - self._target_arrival_s > s.target_timeout_s:
            self._end_hold()
            out.append(StatusText(SEVERITY_NOTICE, "intercept ended: target updates stopped"))
            return
        board = self._board
        if board is None or self._board_lost or self._board_fault(board):
            self._freeze(hold, "board fault", out)
            return
        if board.flags & _PARKING:
            self._freeze(hold, "board parking", out)
            return
        ahead = s.actuation_delay_s + self._scheduler.interval_s + self._hold_period_s / 2
        estimate = self._attitude_now(now, ahead)
        if estimate is None:
            self._freeze(hold, "attitude stale", out)
            return
        if estimate.tilt_rad > s.tilt_limit_rad:
            self._freeze(hold, "tilt limit", out)
            return
        point = hold.point
        if hold.intercept:
            point = self._intercept_point(now, ahead, estimate) or point
        try:
            if not all(math.isfinite(v) for v in point):
                raise RefusedError(Refusal.NOT_FINITE, f"predicted target {point} is not finite")
            target_arm, gravity = self._to_arm_with(estimate, now, hold.frame, point)
            choice = self._choose(target_arm, gravity)
            goal = choice.candidates[choice.chosen or 0].q
            # The joints are paced to arrive together (below), so the arm follows the straight
            # joint-space line from where it is: that line is checked. Its first pose is where the
            # arm already is (it can sit a quantisation step outside a face it is tracking):
            # moving can only be checked, not undone.
            start = self._current_q()
            violation = path_violation(s.arm, s.region, start, goal, include_start=False)
            on_the_way = None
            if violation is not None:
                # Where the straight way leaves the region, go as far along it as is safe: the
                # next re-solve starts from nearer the goal (a way round opens as the arm turns),
                # instead of the arm waiting where it is while the target passes.
                on_the_way = safe_part_of_line(s.arm, s.region, start, goal)
                if on_the_way is None:
                    raise RefusedError(Refusal.WORK_REGION, violation)
        except RefusedError as refused:
            self._resolved_ok = False
            self._counters.refusals[refused.refusal] += 1
            out.append(TargetRefused(refused.refusal, refused.text))
            return
        # only a goal on the target itself counts as on the target (for a grab that waits)
        self._resolved_ok = on_the_way is None
        if on_the_way is not None:
            goal = on_the_way
            self._counters.refusals[Refusal.WORK_REGION] += 1
            out.append(TargetRefused(Refusal.WORK_REGION, f"{violation}; going part of the way"))
        if hold.frozen_reason:
            out.append(StatusText(SEVERITY_NOTICE, f"hold resumed after {hold.frozen_reason}"))
            hold.frozen_reason = ""
        last = self._goal_q
        if last is not None and max(abs(a - b) for a, b in zip(last, goal, strict=True)) < (
            TICK_RAD / 2
        ):
            return  # the servos could not tell the difference: spare the wire
        self._send(goal, synchronised_speeds(s.arm, start, goal), MagnetAction.KEEP, HOLD_OWNER)

    def _to_arm_with(
        self,
        estimate: AttitudeEstimate,
        now: float,
        frame: TargetFrame,
        point: Vec3,
        later_s: float = 0.0,
    ) -> tuple[Vec3, Vec3]:
        """A LEVEL or LOCAL_NED point in the arm frame, and gravity there, for ``estimate``.

        For LOCAL_NED the vehicle's position is dead-reckoned to when the arm acts, plus
        ``later_s`` (s).
        """
        s = self.settings
        gravity = gravity_in_arm(estimate.roll, estimate.pitch, s.mount)
        if frame is TargetFrame.LEVEL:
            return level_target_to_arm(point, estimate.roll, estimate.pitch, s.mount), gravity
        position = self._position
        if position is None or now - self._position_arrival_s > s.position_stale_s:
            raise RefusedError(Refusal.NO_POSITION, "LOCAL_POSITION_NED stale or missing")
        vehicle = position.position_ned_m
        if all(math.isfinite(v) for v in position.velocity_ned_m_s):
            # Dead-reckon the vehicle to when the arm acts.
            dt = max(0.0, now - self._position_arrival_s) + s.actuation_delay_s + later_s
            v = position.velocity_ned_m_s
            vehicle = (vehicle[0] + v[0] * dt, vehicle[1] + v[1] * dt, vehicle[2] + v[2] * dt)
        arm_target = ned_target_to_arm(
            point, vehicle, estimate.roll, estimate.pitch, estimate.yaw, s.mount
        )
        return arm_target, gravity

    def _intercept_point(
        self, now: float, ahead_s: float, estimate: AttitudeEstimate
    ) -> Vec3 | None:
        """Where the tracked target will be when the arm gets there (tracking frame)."""
        t_vehicle = self._clock.to_vehicle(now + ahead_s)
        if t_vehicle is None:
            return None
        hold = self._hold
        assert hold is not None
        s = self.settings
        start = self._current_q()

        def travel_time(point: Vec3) -> float:
            try:
                target_arm, gravity = self._to_arm_with(estimate, now, hold.frame, point)
                choice = choose_solution(s.arm, s.region, target_arm, start, gravity, s.phi_tie_rad)
            except (RefusedError, InvalidInputError):
                return math.inf
            best = choice.solution
            return math.inf if best is None else best.travel_s

        tracker = self._tracker

        def predict(tau: float) -> Vec3 | None:
            predicted = tracker.predict(t_vehicle + tau)
            return None if predicted is None else predicted.position

        meet = earliest_meeting(predict, travel_time)
        return None if meet is None else meet.point

    def _tracked_in_arm(
        self, now: float, estimate: AttitudeEstimate, ahead_s: float, later_s: float
    ) -> Vec3 | None:
        """The intercept's target predicted ``ahead_s`` (s) from ``now``, in the arm frame
        (``_to_arm_with``, the vehicle dead-reckoned ``later_s`` past when the arm acts); None
        without an intercept, a track, the vehicle clock or a fresh position."""
        hold = self._hold
        t_vehicle = self._clock.to_vehicle(now + ahead_s)
        if hold is None or not hold.intercept or t_vehicle is None:
            return None
        predicted = self._tracker.predict(t_vehicle)
        if predicted is None:
            return None
        try:
            return self._to_arm_with(estimate, now, hold.frame, predicted.position, later_s)[0]
        except RefusedError:
            return None

    def _target_stays_in_reach(self, now: float) -> bool:
        """Whether the tracked target is predicted to stay where the arm can take it (a valid
        solution) until the magnet is on (``GRAB_ON_AHEAD_S``): a grab started as the target is
        leaving would magnetise beside the object."""
        estimate = self._attitude_now(now)
        if estimate is None:
            return False
        gravity = gravity_in_arm(estimate.roll, estimate.pitch, self.settings.mount)
        for ahead in (0.5 * GRAB_ON_AHEAD_S, GRAB_ON_AHEAD_S):
            target_arm = self._tracked_in_arm(now, estimate, ahead, ahead)
            if target_arm is None:
                return False
            try:
                choice = self._choose(target_arm, gravity)
            except (RefusedError, InvalidInputError):
                return False
            best = choice.solution
            # and the arm can follow it there in time (not by a sweep to another IK branch)
            if best is None or best.travel_s > ahead:
                return False
        return True

    def _freeze(self, hold: _Hold, reason: str, out: list[OutputEvent]) -> None:
        self._resolved_ok = False
        if hold.frozen_reason != reason:
            hold.frozen_reason = reason
            out.append(StatusText(SEVERITY_WARNING, f"hold frozen: {reason}"))

    # ------------------------------------------------------------------ small helpers

    def _send(self, q: Vec3, speeds: Vec3, magnet: MagnetAction, owner: int) -> int:
        seq = self._next_seq(owner)
        self._goal_q = q
        self._scheduler.submit(BoardCommandOut(seq, q, speeds, magnet))
        return seq

    def _send_magnet(self, action: MagnetAction, owner: int) -> int:
        seq = self._next_seq(owner)
        self._scheduler.submit_magnet(MagnetCommandOut(seq, action))
        return seq

    def _next_seq(self, owner: int) -> int:
        seq = self._seq
        self._seq = (seq + 1) % SEQ_MODULO
        self._owners[seq] = owner
        return seq

    def _current_q(self) -> Vec3:
        """Where the arm is (measured), else the park pose the firmware boots into."""
        return self._board.joints_rad if self._board is not None else self.settings.arm.park_rad

    def _current_goal(self) -> Vec3:
        """The last goal sent, else where the arm is."""
        return self._goal_q if self._goal_q is not None else self._current_q()

    def _hold_speeds(self) -> Vec3:
        j = self.settings.arm.joints
        return (j[0].max_speed_rad_s, j[1].max_speed_rad_s, j[2].max_speed_rad_s)

    def _magnet_near(self, q: Vec3, goal: Vec3) -> bool:
        """Whether the magnet at joints ``q`` is within ``GRAB_ON_TARGET_M`` of it at ``goal``."""
        if not all(math.isfinite(v) for v in q):
            return False
        arm = self.settings.arm
        here, there = forward(arm, q).end_effector, forward(arm, goal).end_effector
        return math.dist(here, there) <= GRAB_ON_TARGET_M

    def _near(self, a: Vec3, b: Vec3) -> bool:
        tol = self.settings.move_tolerance_rad
        return abs(a[0] - b[0]) <= tol and abs(a[1] - b[1]) <= tol and abs(a[2] - b[2]) <= tol


def _tick_mapping(arm: ArmModel) -> tuple[tuple[float, int], ...]:
    """What turns joint angles into servo ticks: each joint's zero tick and sign."""
    return tuple((j.zero_tick, j.sign) for j in arm.joints)


def _recalibrated(q: Vec3, old: ArmModel, new: ArmModel) -> Vec3:
    """Joint angles ``q`` under ``old``'s calibration, re-read under ``new``'s (same ticks)."""
    out = []
    for angle, a, b in zip(q, old.joints, new.joints, strict=True):
        tick = a.zero_tick + a.sign * angle / TICK_RAD
        out.append(b.tick_to_angle(tick))
    return (out[0], out[1], out[2])
