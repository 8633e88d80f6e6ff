"""The controller core: ``step(now, event) -> outputs``. No clock reads, no I/O, no randomness.

One instance owns the arm's state. Every input (attitude, position, requests, streamed targets,
board status and refusals, timer ticks) goes through ``step`` with the companion's monotonic time
``now`` (s); what comes back is board commands, request progress, refusals and events for
people. The same event sequence always gives the same outputs, so live runs, tests and log
replay share this code.

``Controller`` dispatches each input to the part that owns it (docs/controller.md):

- ``session.BoardSession``: the board as reported and trusted, and the commands on their way to
  it (seq, owners, pacing, re-send, re-learning);
- ``requests.RequestRunner``: a move, park or magnet request, its phases a transition table
  (``phases``);
- ``tracking.Tracker``: hold, intercept and a grab on a tracked target;
- ``vehicle.VehicleState``: attitude and position.

The arm state is derived from the board's reported joints, never from what was asked: BOOTING
until the first board status (and the board's INFO), then PARKED / IDLE / MOVING / HOLDING;
FAULT while the board is lost, a servo reports an error or its servos are not confirmed. The
magnet state is exactly what the board reports (UNKNOWN before the first status).

Safety: every goal is checked against the travel limits and the work region, and so is the
joint-space path to it; a magnet action is sent only for an explicit request (a move with a
magnet action, or a magnet request), never because something failed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar

from payload_ctrl.core.events import (
    ArmState,
    BoardFlags,
    BoardIdentity,
    BoardRefusal,
    BoardStatus,
    ControlRequest,
    InputEvent,
    MagnetAction,
    MagnetRequest,
    MagnetState,
    MoveRequest,
    OutputEvent,
    ParkRequest,
    Refusal,
    Requester,
    RequestState,
    RequestUpdate,
    Severity,
    StatusText,
    StopRequest,
    TargetUpdate,
    Tick,
    VehiclePosition,
)
from payload_ctrl.core.grab import GrabEstimate
from payload_ctrl.core.phases import Phase
from payload_ctrl.core.refusals import Counters
from payload_ctrl.core.requests import RequestRunner
from payload_ctrl.core.session import HOLD_OWNER, STOP_OWNER, BoardSession
from payload_ctrl.core.settings import ControllerSettings
from payload_ctrl.core.status import ControllerStatus, ground_angle_rad
from payload_ctrl.core.tracking import Tracker
from payload_ctrl.core.vehicle import VehicleState
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.kinematics import forward, gravity_in_arm
from payload_ctrl.kinematics.frames import LEVEL_GRAVITY
from payload_ctrl.vectors import NAN3

CORE_REQUEST_ID = 0
"""The id of a request the core makes itself (the park as the vehicle descends); requests
from outside are numbered from 1."""
IDLE_WAKEUP_S = 1.0
"""With nothing timed pending, the core still wants a tick this often (s)."""
_AFTER = 1e-6
"""Timeouts fire when strictly exceeded: wake just after them."""

Event = TypeVar("Event")
Handler = Callable[[float, Any, list[OutputEvent]], None]


class _Handlers:
    """The handler of each input type; :meth:`add` checks that a handler takes its type."""

    def __init__(self) -> None:
        self.by_type: dict[type, Handler] = {}

    def add(
        self, kind: type[Event], handler: Callable[[float, Event, list[OutputEvent]], None]
    ) -> None:
        self.by_type[kind] = handler


class Controller:
    """The sans-I/O controller core.

    Parameters
    ----------
    settings:
        Arm, region, mount, gates, rates and timeouts.
    """

    def __init__(self, settings: ControllerSettings) -> None:
        self.settings = settings
        s = self.settings
        self._counters = Counters()
        self._vehicle = VehicleState(s)
        self._session = BoardSession(s, self._counters)
        self._tracker = Tracker(s, self._session, self._vehicle, self._counters)
        self._requests = RequestRunner(
            s, self._session, self._vehicle, self._tracker, self._counters
        )
        self._last_now = -math.inf
        self._parked_for_descent = False
        """The descent under way has had its park (one per descent)."""
        self.clock_steps_back = 0
        """Steps whose ``now`` was earlier than a previous one (taken as no time passing)."""
        handlers = _Handlers()
        handlers.add(AttitudeSample, self._vehicle.on_attitude)
        handlers.add(VehiclePosition, self._on_position)
        handlers.add(BoardStatus, self._on_board_status)
        handlers.add(BoardRefusal, self._on_board_refusal)
        handlers.add(BoardIdentity, self._on_board_identity)
        handlers.add(MoveRequest, self._requests.on_move)
        handlers.add(ParkRequest, self._requests.on_park)
        handlers.add(MagnetRequest, self._requests.on_magnet)
        handlers.add(StopRequest, self._on_stop)
        handlers.add(TargetUpdate, self._on_target)
        handlers.add(ControlRequest, self._on_ignored)
        handlers.add(Tick, self._on_ignored)
        self._handlers = handlers.by_type

    def calibration_refusal(self) -> str:
        """Why the arm, its calibration, the region or the mount may not change now ("": may).

        They change only while the arm is settled: no request running, no hold or intercept,
        no command waiting for the wire, no joint moving (as the board last said). A change then
        moves nothing, and no goal in flight was computed with the old calibration.
        """
        request, hold, board = self._requests.request, self._tracker.hold, self._session.board
        if request is not None:
            return f"request {request.request_id} running"
        if hold is not None:
            return "intercepting" if hold.intercept else "holding a point"
        if self._session.waiting_for_wire():
            return "a board command is waiting"
        if board is not None and any(board.moving):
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
        self.settings = settings
        self._session.reconfigure(settings)
        self._vehicle.reconfigure(settings)
        self._tracker.reconfigure(settings)
        self._requests.settings = settings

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
            out.append(StatusText(Severity.WARNING, f"unknown event {type(event).__name__}"))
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
        due = self._session.next_due_s(now + IDLE_WAKEUP_S, _AFTER)
        due = self._requests.next_due_s(due, _AFTER)
        return self._tracker.next_due_s(due, _AFTER)

    def _periodic(self, now: float, out: list[OutputEvent]) -> None:
        requests = self._requests
        if self._session.check_lost(now, out):
            requests.fail(out, Refusal.BOARD_FAULT, "board status lost")
        requests.check_deadline(now, out)
        self._tracker.resolve_if_due(now, out)
        command = self._session.poll(now)
        if command is not None:
            out.append(command)

    # ------------------------------------------------------------------ status

    @property
    def arm_state(self) -> ArmState:
        """The arm state machine's state (derived, never stored)."""
        session = self._session
        board = session.board
        if board is None:
            return ArmState.BOOTING
        waiting = session.trust.waiting
        if session.lost or (session.fault(board) and not waiting):
            return ArmState.FAULT
        if board.flags & BoardFlags.PARKING or waiting:
            return ArmState.BOOTING
        if self._requests.phase is Phase.MOVING:
            return ArmState.MOVING
        if self._tracker.hold is not None:
            return ArmState.HOLDING
        moving = any(board.moving)
        if self._requests.near(board.joints_rad, self.settings.arm.park_rad) and not moving:
            return ArmState.PARKED
        return ArmState.MOVING if moving else ArmState.IDLE

    @property
    def magnet_state(self) -> MagnetState:
        """The magnet as the board last reported it."""
        board = self._session.board
        return MagnetState.UNKNOWN if board is None else board.magnet

    def grab_outlook(self, now: float) -> tuple[bool, GrabEstimate | None]:
        """What a grab in an intercept would find at ``now`` (s), changing nothing: whether its
        wait would magnetise now (``Tracker.on_target_now``) and where the magnet is against
        the tracked target (``core.grab``; None with no intercept or estimate)."""
        tracker, board = self._tracker, self._session.board
        if board is None:
            return False, None
        return tracker.on_target_now(), tracker.grab_estimate(now, board)

    def steadily_on_target(self, now: float) -> bool:
        """Whether the intercept is steadily on its target at ``now`` (s): what the status's
        ON_TARGET flag says (``Tracker.steadily_on_target``)."""
        return self._tracker.steadily_on_target(now)

    def status(self, now: float) -> ControllerStatus:
        """A snapshot for status messages."""
        session, vehicle, tracker = self._session, self._vehicle, self._tracker
        board = session.board
        measured = board.joints_rad if board is not None else NAN3
        estimate = vehicle.attitude_now(now)
        gravity = (
            gravity_in_arm(estimate.roll, estimate.pitch, self.settings.mount)
            if estimate is not None
            else LEVEL_GRAVITY
        )
        if board is not None:
            ee = forward(self.settings.arm, measured).end_effector
            phi_c = ground_angle_rad(measured, gravity)
        else:
            ee, phi_c = NAN3, math.nan
        att_counters = vehicle.filter.counters()
        sched = session.scheduler.counters()
        hold = tracker.hold
        request = self._requests.request
        goal = session.goal_q
        return ControllerStatus(
            arm_state=self.arm_state,
            magnet=self.magnet_state,
            measured_q=measured,
            goal_q=goal if goal is not None else NAN3,
            end_effector_m=ee,
            phi_c_rad=phi_c,
            holding=hold is not None and not hold.intercept,
            intercepting=hold is not None and hold.intercept,
            hold_frozen=hold is not None and bool(hold.frozen_reason),
            grab_missed=tracker.grab_missed,
            on_target=tracker.steadily_on_target(now),
            attitude_fresh=estimate is not None,
            attitude_age_s=now - vehicle.attitude_arrival_s,
            position_fresh=vehicle.position_fresh(now),
            tilt_rad=estimate.tilt_rad if estimate is not None else math.nan,
            roll_rad=estimate.roll if estimate is not None else math.nan,
            pitch_rad=estimate.pitch if estimate is not None else math.nan,
            board_alive=board is not None and not session.lost,
            board_age_s=now - session.arrival_s,
            board_boot_count=board.boot_count if board is not None else -1,
            servo_errors=board.servo_errors if board is not None else (0, 0, 0),
            active_request=request.request_id if request is not None else -1,
            refusals=dict(self._counters.refusals),
            board_refusals=self._counters.board_refusals,
            servo_error_onsets=self._counters.servo_error_onsets,
            commands_sent=sched.sent,
            commands_replaced=sched.replaced,
            commands_resent=self._counters.resent,
            attitude_accepted=att_counters.accepted,
            attitude_dropped=att_counters.dropped,
            targets_dropped=tracker.track.counters().dropped,
        )

    def target_distance_m(self, now: float) -> float:
        """How far (m) the magnet (measured joints) is from the intercept's tracked target now,
        as a grab judges a miss; NaN without one (no intercept, track, attitude or position)."""
        board = self._session.board
        estimate = self._tracker.grab_estimate(now, board) if board is not None else None
        return math.nan if estimate is None else estimate.miss_m

    # ------------------------------------------------------------------ inputs for several parts

    def _on_board_status(self, now: float, status: BoardStatus, out: list[OutputEvent]) -> None:
        session, requests, tracker = self._session, self._requests, self._tracker
        previous = session.board
        if status.magnet is not MagnetState.ON and status.magnet is not MagnetState.UNKNOWN:
            tracker.grab_missed = False
        tracker.on_magnet_status(now, status)  # before the grab is judged at this STATUS
        if session.on_status(now, status, out):
            requests.fail(out, Refusal.BOARD_FAULT, "board rebooted")
            if tracker.hold is not None:
                tracker.end_hold()
                out.append(StatusText(Severity.WARNING, "hold ended: the board rebooted"))
        why = session.status_fault(previous, status, out)
        if why:
            requests.fail(out, Refusal.BOARD_FAULT, why)
        else:
            requests.advance(now, out)
        # after the request's own fate is known: only a live owner has anything re-sent
        session.check_taken(now, status, self._owner_live, out)

    def _owner_live(self, owner: int) -> bool:
        """Whether the owner of a board command still wants it: the hold, not frozen; a stop,
        with nothing running since; a request, still running."""
        if owner == HOLD_OWNER:
            return self._tracker.live()
        request = self._requests.request
        if owner == STOP_OWNER:
            return request is None and self._tracker.hold is None
        return request is not None and request.request_id == owner

    def _on_board_identity(
        self, now: float, identity: BoardIdentity, out: list[OutputEvent]
    ) -> None:
        why = self._session.on_identity(identity, out)
        if why:
            self._requests.fail(out, Refusal.BOARD_FAULT, why)

    def _on_board_refusal(self, now: float, refusal: BoardRefusal, out: list[OutputEvent]) -> None:
        self._session.on_refusal(refusal, out)
        self._requests.on_board_refusal(refusal, out)

    def _on_stop(self, now: float, req: StopRequest, out: list[OutputEvent]) -> None:
        session, tracker = self._session, self._tracker
        self._requests.fail(out, Refusal.NONE, f"stopped by request {req.request_id}")
        if tracker.hold is not None:
            tracker.end_hold()
            out.append(StatusText(Severity.INFO, "hold ended by stop"))
        session.forget_owner(STOP_OWNER)  # an earlier stop's goal is not this one's
        board = session.movable()
        if board is not None:
            session.send(board.joints_rad, self._full_speeds(), MagnetAction.KEEP, STOP_OWNER)
        out.append(RequestUpdate(req.request_id, RequestState.DONE, text="stopped"))

    def _on_position(self, now: float, position: VehiclePosition, out: list[OutputEvent]) -> None:
        """Take the position; the arm parks once a descent starts while it is IDLE (nothing
        running or held) with the magnet OFF: a mission ends parked however it lands."""
        self._vehicle.on_position(now, position, out)
        if not self._vehicle.descending(now):
            self._parked_for_descent = False
            return
        idle = self.arm_state is ArmState.IDLE and self._requests.request is None
        if idle and self.magnet_state is MagnetState.OFF and not self._parked_for_descent:
            self._parked_for_descent = True
            out.append(StatusText(Severity.INFO, "parking: the vehicle descends"))
            asked = len(out)
            self._requests.on_park(now, ParkRequest(CORE_REQUEST_ID, Requester(0, 0)), out)
            for o in out[asked:]:  # nobody outside waits for this request's answer: say it
                if isinstance(o, RequestUpdate) and o.state in (
                    RequestState.REFUSED,
                    RequestState.BUSY,
                ):
                    out.append(StatusText(Severity.WARNING, f"parking refused: {o.text}"))

    def _on_target(self, now: float, update: TargetUpdate, out: list[OutputEvent]) -> None:
        request = self._requests.request
        running = request.request_id if request is not None else None
        magnet_change = request is not None and request.kind == "magnet"
        waiting = magnet_change and self._requests.phase is Phase.ON_TARGET
        self._tracker.on_target(now, update, running, magnet_change, waiting, out)

    def _on_ignored(self, now: float, event: object, out: list[OutputEvent]) -> None:
        """Ticks carry no data; control is the MAVLink component's business."""

    def _full_speeds(self) -> tuple[float, float, float]:
        j = self.settings.arm.joints
        return (j[0].max_speed_rad_s, j[1].max_speed_rad_s, j[2].max_speed_rad_s)
