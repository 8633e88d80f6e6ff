"""The request runner: a move, park or magnet request from acceptance to DONE or FAILED.

A request goes through the phases of ``payload_ctrl.core.phases`` (each change checked against
its transition table): a move or park is MOVING through its waypoints until the measured joints
are within ``move_tolerance_rad`` of each with nothing moving; its magnet action (if any), or a
magnet request, is MAGNET until the board reports the magnet as asked; a grab during an intercept
waits ON_TARGET first. Times in s (companion clock).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from payload_ctrl.core.decision import decide_move, way_home
from payload_ctrl.core.events import (
    BoardFlags,
    BoardRefusal,
    BoardStatus,
    MagnetAction,
    MagnetRequest,
    MagnetState,
    MoveRequest,
    OutputEvent,
    ParkRequest,
    Refusal,
    RequestState,
    RequestUpdate,
    TargetFrame,
)
from payload_ctrl.core.grab import GRAB_CAPTURE_RADIUS_M, GRAB_CONFIDENCE, GrabEstimate
from payload_ctrl.core.phases import Cue, Phase, next_phase
from payload_ctrl.core.refusals import Counters, RefusedError
from payload_ctrl.core.session import BoardSession
from payload_ctrl.core.settings import ControllerSettings
from payload_ctrl.core.tracking import GRAB_ON_AHEAD_S, GRAB_ON_TARGET_WAIT_S, Tracker
from payload_ctrl.core.vehicle import VehicleState
from payload_ctrl.kinematics.path import synchronised_speeds
from payload_ctrl.vectors import Vec3

MAGNET_GOAL = {MagnetAction.GRAB: MagnetState.ON, MagnetAction.RELEASE: MagnetState.OFF}
MAGNET_BUSY = frozenset({MagnetState.MAGNETISING, MagnetState.DEMAGNETISING})


@dataclass(slots=True)
class RunningRequest:
    """A running request: a move (with waypoints), a park, or a magnet change."""

    request_id: int
    kind: str
    waypoints: list[Vec3]
    magnet: MagnetAction
    hold: tuple[TargetFrame, Vec3] | None
    started_s: float
    deadline_s: float
    seq: int = -1
    start_q: Vec3 = (0.0, 0.0, 0.0)
    reported_decile: int = -1
    aimed: bool = False
    """A grab magnetised on a tracked target: judged against it while the magnet is on."""
    best: GrabEstimate | None = None
    """While the magnet is on for an aimed grab: the arm's likeliest estimate of it on the
    object so far (what a MISSED says)."""
    magnet_wait_until_s: float = math.inf
    """While the board holds the magnet action for the EPM's duty budget, its deadline moves on,
    up to this (set when that wait is first seen)."""


def _spread(grab: GrabEstimate) -> str:
    """A grab estimate's error and probability, as a grab's answer gives them."""
    return (
        f"+-{grab.sigma_m * 1e3:.0f} mm, {grab.probability * 100:.0f} % within"
        f" {GRAB_CAPTURE_RADIUS_M * 1e3:.0f} mm"
    )


class RequestRunner:
    """The request running, if any, and its phase (sans-I/O)."""

    def __init__(
        self,
        settings: ControllerSettings,
        session: BoardSession,
        vehicle: VehicleState,
        tracker: Tracker,
        counters: Counters,
    ) -> None:
        self.settings = settings
        self._session = session
        self._vehicle = vehicle
        self._tracker = tracker
        self._counters = counters
        self.phase = Phase.IDLE
        self.request: RunningRequest | None = None

    def _go(self, cue: Cue) -> None:
        self.phase = next_phase(self.phase, cue)

    def next_due_s(self, due: float, after_s: float) -> float:
        """``due`` or earlier: the running request's deadline (``after_s`` past it)."""
        request = self.request
        return due if request is None else min(due, request.deadline_s + after_s)

    # ------------------------------------------------------------------ requests

    def on_move(self, now: float, req: MoveRequest, out: list[OutputEvent]) -> None:
        try:
            self._session.require_board()
            if req.frame not in (TargetFrame.BODY_FRD, TargetFrame.LEVEL, TargetFrame.LOCAL_NED):
                raise RefusedError(Refusal.UNKNOWN_FRAME, f"unknown frame {req.frame!r}")
            x, y, z = req.target
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
                raise RefusedError(Refusal.NOT_FINITE, f"target must be finite, got {req.target}")
            if req.hold and req.frame is TargetFrame.BODY_FRD:
                raise RefusedError(Refusal.UNKNOWN_FRAME, "hold needs a level or LOCAL_NED target")
            self._require_magnet_free(req.magnet)
            self._require_no_magnet_action_running()
            target_arm, gravity = self._vehicle.to_arm(now, req.frame, req.target)
            waypoints = self._plan(target_arm, gravity)
        except RefusedError as refused:
            self._refuse(out, req.request_id, refused)
            return
        hold = (req.frame, req.target) if req.hold else None
        self._start(now, req.request_id, "move", waypoints, req.magnet, hold, out)

    def on_park(self, now: float, req: ParkRequest, out: list[OutputEvent]) -> None:
        s = self.settings
        try:
            self._session.require_board()
            self._require_no_magnet_action_running()
            way = way_home(s.arm, s.region, self._session.way_starts())
            if isinstance(way, str):
                raise RefusedError(Refusal.WORK_REGION, f"park: {way}")
        except RefusedError as refused:
            self._refuse(out, req.request_id, refused)
            return
        self._start(now, req.request_id, "park", list(way), MagnetAction.KEEP, None, out)

    def on_magnet(self, now: float, req: MagnetRequest, out: list[OutputEvent]) -> None:
        if req.action is MagnetAction.KEEP:
            out.append(RequestUpdate(req.request_id, RequestState.DONE, text="magnet kept"))
            return
        session = self._session
        try:
            session.require_board()
            self._require_magnet_free(req.action, judged_again=True)
            if self.request is not None:
                raise RefusedError(Refusal.BUSY, f"request {self.request.request_id} is running")
        except RefusedError as refused:
            self._refuse(out, req.request_id, refused)
            return
        if req.action is MagnetAction.GRAB and self._tracker.grab_missed:
            # The magnet is on from a missed grab: the arm holds it on the target again and
            # judges it anew for the grab's wait; no magnet command (an EPM that is on takes
            # what it touches, and a release and a new cycle would cost 2 s and duty budget).
            self.request = RunningRequest(
                req.request_id,
                "magnet",
                [],
                req.action,
                None,
                now,
                now + GRAB_ON_TARGET_WAIT_S,
                aimed=True,
            )
            self._go(Cue.GRAB_AGAIN)
            out.append(RequestUpdate(req.request_id, RequestState.IN_PROGRESS, progress_pct=0.0))
            return
        if self._magnet_state() is MAGNET_GOAL[req.action]:
            out.append(RequestUpdate(req.request_id, RequestState.DONE, progress_pct=100.0))
            return
        # A grab in an intercept magnetises once the intercept's goal is on the target itself
        # (never at a goal only part of the way), then holds the magnet on the object until
        # its estimate says it is there (an EPM that is on takes what it touches); with
        # ``grab_waits_for_target`` one with no intercept waits for it to start.
        wait = req.action is MagnetAction.GRAB and (
            self._tracker.intercepting or self.settings.grab_waits_for_target
        )
        request = RunningRequest(
            req.request_id,
            "magnet",
            [],
            req.action,
            None,
            now,
            now + (GRAB_ON_TARGET_WAIT_S if wait else self.settings.magnet_timeout_s),
        )
        self.request = request
        self._go(Cue.GRAB_IN_INTERCEPT if wait else Cue.MAGNET_ACCEPTED)
        if not wait:
            request.seq = session.send_magnet(req.action, req.request_id)
        out.append(RequestUpdate(req.request_id, RequestState.IN_PROGRESS, progress_pct=0.0))

    def on_board_refusal(self, refusal: BoardRefusal, out: list[OutputEvent]) -> None:
        request = self.request
        if request is not None and request.seq == refusal.seq:
            self.fail(out, Refusal.BOARD_REFUSED, f"board refused (reason {refusal.reason})")

    # ------------------------------------------------------------------ gates

    def _magnet_state(self) -> MagnetState:
        board = self._session.board
        return MagnetState.UNKNOWN if board is None else board.magnet

    def _require_no_magnet_action_running(self) -> None:
        """BUSY while a running request still has a magnet action to finish (or the magnet is
        changing): moving away mid-grab would tear the load off or grab nothing."""
        running = self.request
        if running is not None and running.magnet is not MagnetAction.KEEP:
            raise RefusedError(
                Refusal.BUSY, f"request {running.request_id} has a magnet action to finish"
            )
        magnet = self._magnet_state()
        if magnet in MAGNET_BUSY:
            raise RefusedError(Refusal.BUSY, f"magnet is {magnet.name.lower()}")

    def _require_magnet_free(self, action: MagnetAction, judged_again: bool = False) -> None:
        """BUSY while the magnet changes or a request has a magnet action; MISSED for a grab
        while the magnet is on from a missed one, but a grab request (``judged_again``) with a
        target tracked: that one is judged anew (a move's grab would be a no-op reported done)."""
        if action is MagnetAction.KEEP:
            return
        magnet = self._magnet_state()
        if magnet in MAGNET_BUSY:
            raise RefusedError(Refusal.BUSY, f"magnet is {magnet.name.lower()}")
        running = self.request
        if running is not None and running.magnet is not MagnetAction.KEEP:
            raise RefusedError(Refusal.BUSY, f"request {running.request_id} has a magnet action")
        judged = judged_again and self._tracker.intercepting and magnet is MagnetState.ON
        if action is MagnetAction.GRAB and self._tracker.grab_missed and not judged:
            raise RefusedError(
                Refusal.MISSED,
                "the magnet is on from a missed grab: a grab request with a target tracked is"
                " judged anew; else release before grabbing again",
            )

    def _plan(self, target_arm: Vec3, gravity: Vec3) -> list[Vec3]:
        """Waypoints to the chosen pose (``decision.decide_move``: the choice, then the way)."""
        s = self.settings
        session = self._session
        decision = decide_move(
            s.arm,
            s.region,
            target_arm,
            gravity,
            session.current_goal(),
            session.way_starts(),
            s.phi_tie_rad,
        )
        if not decision.accepted:
            raise RefusedError(decision.refusal, decision.reason)
        return list(decision.waypoints)

    # ------------------------------------------------------------------ the lifecycle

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
        if self.request is not None:
            self.fail(out, Refusal.NONE, f"superseded by request {request_id}")
        if self._tracker.hold is not None:
            self._tracker.end_hold()
        s = self.settings
        start = self._session.current_q()
        travel = 0.0
        previous = start
        for q in waypoints:
            travel += s.arm.travel_time_s(previous, q)
            previous = q
        request = RunningRequest(
            request_id,
            kind,
            waypoints,
            magnet,
            hold,
            now,
            now + 1.5 * travel + s.move_timeout_margin_s,
            start_q=start,
        )
        self.request = request
        self._go(Cue.MOVE_ACCEPTED)
        first = waypoints[0]
        request.seq = self._session.send(
            first, synchronised_speeds(s.arm, start, first), MagnetAction.KEEP, request_id
        )
        out.append(RequestUpdate(request_id, RequestState.IN_PROGRESS, progress_pct=0.0))
        request.reported_decile = 0

    def _refuse(self, out: list[OutputEvent], request_id: int, refused: RefusedError) -> None:
        self._counters.refusals[refused.refusal] += 1
        state = RequestState.BUSY if refused.refusal is Refusal.BUSY else RequestState.REFUSED
        out.append(RequestUpdate(request_id, state, refused.refusal, refused.text))

    def fail(
        self, out: list[OutputEvent], refusal: Refusal, text: str, cue: Cue = Cue.FAILED
    ) -> None:
        """FAIL the running request (if any) with ``refusal``; nothing it queued goes out."""
        request = self.request
        if request is None:
            return
        if self.phase is Phase.CONTACT:
            # the magnet is on from a grab not judged on the object: a grab now would be a
            # no-op answered done, so it is judged anew or refused (MISSED sets this too)
            self._tracker.grab_missed = True
        self.request = None
        self._go(cue)
        # what it still had waiting for the wire never goes out (a grab or release above all)
        self._session.forget_owner(request.request_id)
        if refusal is not Refusal.NONE:
            self._counters.refusals[refusal] += 1
        out.append(RequestUpdate(request.request_id, RequestState.FAILED, refusal, text))

    def _finish(self, now: float, cue: Cue, out: list[OutputEvent], text: str = "") -> None:
        request = self.request
        assert request is not None
        self.request = None
        self._go(cue)
        out.append(
            RequestUpdate(request.request_id, RequestState.DONE, text=text, progress_pct=100.0)
        )
        if request.hold is not None:
            frame, point = request.hold
            self._tracker.start_hold(now, frame, point, out)

    def check_deadline(self, now: float, out: list[OutputEvent]) -> None:
        request = self.request
        if request is None or now <= request.deadline_s:
            return
        if self.phase is Phase.CONTACT:
            self._miss(request, out)
        else:
            self.fail(out, Refusal.TIMEOUT, f"{request.kind} not done in time")

    def advance(self, now: float, out: list[OutputEvent]) -> None:
        """Move the running request on from the board's latest STATUS (no fault in it)."""
        request, board = self.request, self._session.board
        if request is None or board is None:
            return
        s = self.settings
        phase = self.phase
        if phase is Phase.MAGNET and board.flags & BoardFlags.MAGNET_PENDING:
            # the board holds the action until the EPM's duty limiter allows a pulse: that wait
            # is not the magnet's own time (bounded by the longest the limiter can ask)
            if request.magnet_wait_until_s == math.inf:
                request.magnet_wait_until_s = now + s.magnet_budget_wait_s + s.magnet_timeout_s
            request.deadline_s = max(
                request.deadline_s, min(now + s.magnet_timeout_s, request.magnet_wait_until_s)
            )
        if phase is Phase.MOVING:
            goal = request.waypoints[0]
            if self.near(board.joints_rad, goal) and not any(board.moving):
                request.waypoints.pop(0)
                if request.waypoints:
                    nxt = request.waypoints[0]
                    request.seq = self._session.send(
                        nxt,
                        synchronised_speeds(s.arm, goal, nxt),
                        MagnetAction.KEEP,
                        request.request_id,
                    )
                elif request.magnet is not MagnetAction.KEEP:
                    self._go(Cue.ARRIVED_FOR_MAGNET)
                    request.deadline_s = now + s.magnet_timeout_s
                    request.seq = self._session.send_magnet(request.magnet, request.request_id)
                else:
                    self._finish(now, Cue.ARRIVED, out)
                    return
            self._report_progress(request, out)
        elif phase is Phase.ON_TARGET:
            # magnetised only while the magnet can still come on within the grab's time
            in_time = now + GRAB_ON_AHEAD_S <= request.started_s + GRAB_ON_TARGET_WAIT_S
            if in_time and self._tracker.on_target_now():
                self._go(Cue.ON_TARGET)
                request.aimed = True
                request.deadline_s = now + s.magnet_timeout_s
                request.seq = self._session.send_magnet(request.magnet, request.request_id)
        elif phase is Phase.CONTACT:
            self._judge_grab(now, board, out)
        elif board.magnet is MAGNET_GOAL[request.magnet]:
            if request.aimed:
                self._go(Cue.MAGNET_ON_FOR_CONTACT)
                # the grab's own wait, and at least this one judgement
                request.deadline_s = max(now, request.started_s + GRAB_ON_TARGET_WAIT_S)
                self._judge_grab(now, board, out)
            else:
                self._finish(now, Cue.MAGNET_AS_ASKED, out)

    def _judge_grab(self, now: float, board: BoardStatus, out: list[OutputEvent]) -> None:
        """A grab in an intercept, the magnet ON, at a board STATUS: DONE once the camera's fixes
        show the object keep with the magnet within the capture radius at ``GRAB_CONFIDENCE``
        (``GrabEstimate.on_target``); until then the magnet stays on the target, the likeliest
        look kept for the text (MISSED when the grab's wait ends, ``_miss``). A STATUS that does
        not show the magnet ON is not a look."""
        request = self.request
        assert request is not None
        if now > request.deadline_s:  # a STATUS after the grab's time is not a look
            self._miss(request, out)
            return
        on = board.magnet is MagnetState.ON
        grab = self._tracker.grab_estimate(now, board) if on else None
        if grab is not None and grab.on_target:
            self._tracker.grab_missed = False
            self._finish(
                now,
                Cue.ON_THE_OBJECT,
                out,
                f"on the target: the magnet, on, came {grab.miss_m * 1e3:.0f} mm from it"
                f" ({_spread(grab)}), the object keeping with it",
            )
        elif grab is not None:
            best = request.best
            # a look by the fixes before any by the track: only those can answer done
            better = best is None or (grab.held, grab.probability, -grab.miss_m) > (
                best.held,
                best.probability,
                -best.miss_m,
            )
            request.best = grab if better else best
        if now >= request.deadline_s and self.request is request:
            self._miss(request, out)

    def _miss(self, request: RunningRequest, out: list[OutputEvent]) -> None:
        """The grab's wait is over and the magnet, on, was never on the object by the arm's
        estimate: MISSED (it is on, holding nothing as far as the arm can tell)."""
        self._tracker.grab_missed = True
        best = request.best
        if best is None:
            why = "not judged: the target's track or the vehicle's position was lost"
        else:
            short = (
                f", under {GRAB_CONFIDENCE * 100:.0f} %)"
                if best.held
                else "), the object never seen keeping with it"
            )
            why = (
                f"the magnet, on, was at best {best.miss_m * 1e3:.0f} mm from the target"
                f" ({_spread(best)}{short}"
            )
        self.fail(
            out,
            Refusal.MISSED,
            f"grab missed: {why}; it is on: grab again to go on, or release",
            Cue.MISSED,
        )

    def _report_progress(self, request: RunningRequest, out: list[OutputEvent]) -> None:
        board = self._session.board
        assert board is not None
        if not all(math.isfinite(v) for v in board.joints_rad):
            return
        final = request.waypoints[-1] if request.waypoints else board.joints_rad
        total = max(abs(a - b) for a, b in zip(request.start_q, final, strict=True)) + 1e-9
        left = max(abs(a - b) for a, b in zip(board.joints_rad, final, strict=True))
        share = 0.8 if request.magnet is not MagnetAction.KEEP else 1.0
        pct = max(0.0, min(99.0, 100.0 * share * (1.0 - left / total)))
        decile = int(pct // 10)
        if decile > request.reported_decile:
            request.reported_decile = decile
            out.append(
                RequestUpdate(request.request_id, RequestState.IN_PROGRESS, progress_pct=pct)
            )

    def near(self, a: Vec3, b: Vec3) -> bool:
        """Whether joints ``a`` are within ``move_tolerance_rad`` of ``b``, each."""
        tol = self.settings.move_tolerance_rad
        return abs(a[0] - b[0]) <= tol and abs(a[1] - b[1]) <= tol and abs(a[2] - b[2]) <= tol
