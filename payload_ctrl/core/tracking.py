"""Hold and intercept: keep the magnet on a point fixed in the level frame or LOCAL_NED, or meet
a streamed target, re-solved at ``hold_rate_hz`` for when each goal will act; and whether a grab
during an intercept may magnetise, and where its magnet is against the target. Times in s
(companion clock), distances in m.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from payload_ctrl.core.contact import ContactWindow
from payload_ctrl.core.decision import choice_refusal
from payload_ctrl.core.events import (
    BoardFlags,
    BoardStatus,
    MagnetAction,
    MagnetState,
    OutputEvent,
    Refusal,
    Severity,
    StatusText,
    TargetFrame,
    TargetRefused,
    TargetUpdate,
)
from payload_ctrl.core.grab import (
    GRAB_CAPTURE_RADIUS_M,
    GrabEstimate,
    capture_probability,
    estimate_error_m,
)
from payload_ctrl.core.intercept import earliest_meeting
from payload_ctrl.core.refusals import Counters, RefusedError
from payload_ctrl.core.session import HOLD_OWNER, BoardSession
from payload_ctrl.core.settings import ControllerSettings
from payload_ctrl.core.vehicle import VehicleState
from payload_ctrl.errors import InvalidInputError
from payload_ctrl.estimation.attitude import AttitudeEstimate
from payload_ctrl.estimation.target_track import TargetTracker
from payload_ctrl.kinematics import Choice, choose_solution, forward, gravity_in_arm
from payload_ctrl.kinematics.detour import step_toward
from payload_ctrl.kinematics.path import (
    paced_speeds,
    synchronised_speeds,
    way_violation,
    within_half_tick,
)
from payload_ctrl.vectors import Vec3

GRAB_ON_AHEAD_S = 1.0
"""How long (s) after its command the board reports the magnet ON, about (the EPM's 0.75 s
cycle and the report)."""
GRAB_ON_TARGET_WAIT_S = 4.5
"""How long a grab during an intercept may take (s), from its request to its answer: the wait
for a goal on the target, the magnet's cycle and the contact after it; within the 5 s PX4 holds
a mission's DO_GRIPPER for its ACK (MIS_PD_TO)."""
ON_TARGET_STEADY_S = 0.5
ON_TARGET_WINDOW_S = 1.5
"""How long (s) an intercept's re-solves must have found goals on the target itself, in all
over the last ``ON_TARGET_WINDOW_S`` (s) and now, before the arm says it is steadily on it
(PAYLOAD_STATUS_FLAGS_ON_TARGET): a capture script's cue to grab. A vehicle still closing on the
object passes it through the arm's room once, in a few tenths of a second; a deck's heave brings
it through again and again, each time for a few tenths (sea state 3 against the arm's 40 mm
room), and asked for 0.5 s without a break, 6 of 500 deck missions never grabbed."""
MODEL_SET_AIM_S = (0.25, 0.75)
"""How far ahead (s) an intercept's meeting is aimed by the model set alone, and from how far by
the constant-velocity path alone (linearly between): the model set averages a still object's
fixes near the meeting (the arm tracking it), the constant-velocity filter takes up a drift that
has just started sooner (a dash from afar)."""


@dataclass(slots=True)
class Hold:
    """Keep the magnet on a point fixed in ``frame`` (LEVEL or LOCAL_NED), or intercept a track."""

    frame: TargetFrame
    point: Vec3
    intercept: bool = False
    frozen_reason: str = ""


class Tracker:
    """The hold or intercept in force, if any, and its re-solves (sans-I/O)."""

    def __init__(
        self,
        settings: ControllerSettings,
        session: BoardSession,
        vehicle: VehicleState,
        counters: Counters,
    ) -> None:
        self.settings = settings
        self._session = session
        self._vehicle = vehicle
        self._counters = counters
        self.track = TargetTracker(settings.target_track)
        self.hold: Hold | None = None
        self.period_s = 1.0 / settings.hold_rate_hz
        self.target_arrival_s = -math.inf
        self.next_resolve_s = -math.inf
        self.resolved_ok = False
        """Whether the latest re-solve of a hold or intercept found a goal (not refused)."""
        self.on_target_since_s: float | None = None
        """Since when (s) every re-solve has found a grab on the target now
        (``on_target_now``); None while the latest did not."""
        self._on_target_runs: deque[tuple[float, float]] = deque()
        """(from s, to s) of the earlier runs of such re-solves, over ``ON_TARGET_WINDOW_S``."""
        self._on_target_last_s = -math.inf
        """The latest re-solve that found a grab on the target (s)."""
        self.contact = ContactWindow(settings.target_track.position_std_m)
        """The fixes against the magnet while it is ON (``core.contact``)."""
        self.grab_missed = False
        """The magnet is on from a grab that missed its target (holding nothing): another grab
        would be a no-op reported done, so it is refused until the magnet is seen off."""

    def reconfigure(self, settings: ControllerSettings) -> None:
        self.settings = settings
        self.period_s = 1.0 / settings.hold_rate_hz
        self.contact.set_fix_noise(settings.target_track.position_std_m)

    @property
    def intercepting(self) -> bool:
        return self.hold is not None and self.hold.intercept

    def live(self) -> bool:
        """Whether the hold wants its goals (it runs and is not frozen)."""
        return self.hold is not None and not self.hold.frozen_reason

    def start_hold(
        self, now: float, frame: TargetFrame, point: Vec3, out: list[OutputEvent]
    ) -> None:
        """Hold a point reached by a move."""
        self.hold = Hold(frame, point)
        self.next_resolve_s = now
        out.append(StatusText(Severity.INFO, f"holding a {frame.value} point"))

    def end_hold(self) -> None:
        """End the hold (or intercept): its goals waiting for the wire or a re-send never go out."""
        self.hold = None
        self.resolved_ok = False
        self.on_target_since_s = None
        self._on_target_runs.clear()
        self.contact.clear()
        self._session.forget_owner(HOLD_OWNER)

    def next_due_s(self, due: float, after_s: float) -> float:
        """``due`` or earlier: the next re-solve and the intercept's target timeout."""
        hold = self.hold
        if hold is not None:
            due = min(due, self.next_resolve_s)
            if hold.intercept:
                due = min(due, self.target_arrival_s + self.settings.target_timeout_s + after_s)
        return due

    # ------------------------------------------------------------------ streamed targets

    def on_target(
        self,
        now: float,
        update: TargetUpdate,
        running: int | None,
        magnet_change: bool,
        grab_waiting: bool,
        out: list[OutputEvent],
    ) -> None:
        """Start or feed an intercept; refused while request ``running`` runs (None: none),
        unless it is a magnet change (``magnet_change``) in the intercept being fed, or a grab
        with no intercept still waiting for one (``grab_waiting``: the magnet not yet sent),
        which this update may start."""
        try:
            if not all(math.isfinite(v) for v in update.target):
                raise RefusedError(Refusal.NOT_FINITE, "streamed target must be finite")
            if update.frame is TargetFrame.BODY_FRD:
                raise RefusedError(
                    Refusal.UNKNOWN_FRAME, "intercept needs a level or LOCAL_NED target"
                )
            if update.frame not in (TargetFrame.LEVEL, TargetFrame.LOCAL_NED):
                raise RefusedError(Refusal.UNKNOWN_FRAME, f"unknown frame {update.frame!r}")
            hold = self.hold
            tracking = hold is not None and hold.intercept and hold.frame is update.frame
            # A magnet change (the grab) does not move the arm: the intercept it happens in
            # keeps its track, or the grab would be made on a stale prediction.
            starts_for_grab = grab_waiting and not self.intercepting
            if running is not None and not ((magnet_change and tracking) or starts_for_grab):
                raise RefusedError(Refusal.BUSY, f"request {running} is running")
            t = update.time_boot_s
            if not math.isfinite(t):
                t_vehicle = self._vehicle.clock.to_vehicle(now)
                if t_vehicle is None:
                    raise RefusedError(Refusal.STALE_ATTITUDE, "no vehicle clock yet")
                t = t_vehicle
        except RefusedError as refused:
            self._counters.refusals[refused.refusal] += 1
            out.append(TargetRefused(refused.refusal, refused.text))
            return
        hold = self.hold
        starting = hold is None or not hold.intercept or hold.frame is not update.frame
        # A new track is tried on a fresh tracker: a refused update changes nothing at all.
        tracker = TargetTracker(self.settings.target_track) if starting else self.track
        target = update.target
        if update.frame is TargetFrame.LOCAL_NED:
            # tracked where the vehicle's own motion puts it, the estimate's wander taken out
            o = self._vehicle.wander.at(t)
            target = (target[0] - o[0], target[1] - o[1], target[2] - o[2])
        verdict = tracker.update(t, target, update.velocity)
        if not starting:  # the camera's fix, whether the track's models expected it or not
            self._note_contact(now, update.frame, update.target, t)
        if not verdict.accepted:
            self._counters.refusals[Refusal.OUT_OF_RANGE] += 1
            out.append(
                TargetRefused(Refusal.OUT_OF_RANGE, f"target update dropped: {verdict.drop}")
            )
            return
        self.target_arrival_s = now
        if starting:
            self.track = tracker
            self.end_hold()  # the hold it replaces wants nothing any more
            self.hold = Hold(update.frame, update.target, intercept=True)
            self.next_resolve_s = now
            out.append(StatusText(Severity.INFO, f"intercepting a {update.frame.value} target"))

    def _note_contact(self, now: float, frame: TargetFrame, point: Vec3, t_vehicle: float) -> None:
        """A fix (``frame``, m) stamped ``t_vehicle`` (s, vehicle clock) into the arm frame with
        the attitude and the vehicle at its stamp, for ``contact`` while the magnet is ON."""
        vehicle = self._vehicle
        t = vehicle.clock.to_companion(t_vehicle)
        if not self.contact.watching or t is None or vehicle.attitude_now(now) is None:
            return  # no fresh attitude: the fix cannot be placed
        estimate = vehicle.filter.estimate_at(t_vehicle)
        if estimate is None:
            return
        try:
            fix, _ = vehicle.to_arm_with(
                estimate, now, frame, point, t - now - self.settings.actuation_delay_s
            )
        except RefusedError:
            return
        self.contact.on_fix(t, fix)

    # ------------------------------------------------------------------ re-solving

    def resolve_if_due(self, now: float, out: list[OutputEvent]) -> None:
        if (
            self.hold is not None
            and now >= self.next_resolve_s
            and not self._session.arm_goal_in_flight()
        ):
            # one arm goal at a time: the next is checked from where the board showed this one
            # taken, and the STATUS that answers it comes within the wire's round trip
            self.next_resolve_s = now + self.period_s
            self._resolve(now, out)
            since, runs = self.on_target_since_s, self._on_target_runs
            if self.on_target_now():
                self.on_target_since_s = now if since is None else since
                self._on_target_last_s = now
            elif since is not None:
                runs.append((since, self._on_target_last_s))
                self.on_target_since_s = None
            while runs and runs[0][1] < now - ON_TARGET_WINDOW_S:
                runs.popleft()

    def _resolve(self, now: float, out: list[OutputEvent]) -> None:
        """Re-solve a hold or an intercept for when the command will act."""
        hold = self.hold
        assert hold is not None
        s = self.settings
        session = self._session
        if hold.intercept and now - self.target_arrival_s > s.target_timeout_s:
            self.end_hold()
            out.append(StatusText(Severity.NOTICE, "intercept ended: target updates stopped"))
            return
        board = session.movable()
        if board is None:
            self._freeze(hold, "board fault", out)
            return
        if board.flags & BoardFlags.PARKING:
            self._freeze(hold, "board parking", out)
            return
        if session.turning_unknown:
            self._freeze(hold, "servos turning to a goal not known", out)
            return
        # A hold's joints are paced to be at the goal when the next re-solve's goal takes over
        # (``until_next``), the goal where the magnet must be the actuation delay later. An
        # intercept dashes for where the target will be: the joints at full pace, arriving
        # together, the goal for the middle of the command's interval.
        until_next = session.scheduler.interval_s + self.period_s
        if hold.intercept:
            until_next -= self.period_s / 2
        ahead = s.actuation_delay_s + until_next
        estimate = self._vehicle.attitude_now(now, ahead)
        if estimate is None:
            self._freeze(hold, "attitude stale", out)
            return
        if estimate.tilt_rad > s.tilt_limit_rad:
            self._freeze(hold, "tilt limit", out)
            return
        aimed = self._intercept_point(now, ahead, estimate) if hold.intercept else None
        try:
            if aimed is None:  # the vehicle where it will be then, as the attitude and target are
                target_arm, gravity = self._vehicle.to_arm_with(
                    estimate, now, hold.frame, hold.point, until_next
                )
            else:
                target_arm, gravity = aimed
            if not all(math.isfinite(v) for v in target_arm):
                raise RefusedError(
                    Refusal.NOT_FINITE, f"predicted target {target_arm} is not finite"
                )
            choice = self._choose(target_arm, gravity)
            goal = choice.candidates[choice.chosen or 0].q
            # A hold's joints are paced to be at the goal when the next goal takes over, from
            # where the last STATUS saw it (at the cap if they cannot): the arm moves on as the
            # target does instead of arriving early and waiting. The servos' way is checked from
            # where they may be when it lands (``way_starts``); its first pose is where the arm
            # already is (it can sit a quantisation step outside a face it is tracking): moving
            # can only be checked, not undone.
            starts = session.way_starts()
            start = starts.measured
            seen_s = now - session.arrival_s  # how old the measured start is (s)
            due_s = until_next + (seen_s if math.isfinite(seen_s) else 0.0)
            speeds = (
                synchronised_speeds(s.arm, start, goal)
                if hold.intercept
                else paced_speeds(s.arm, start, goal, due_s)
            )
            violation = way_violation(
                s.arm, s.region, starts, goal, speeds=speeds, include_start=False
            )
            on_the_way = None
            if violation is not None:
                # Where the straight way leaves the region, step round the face or go as far
                # along it as is safe: the next re-solve starts from nearer the goal, instead of
                # the arm waiting where it is while the target passes.
                on_the_way = step_toward(s.arm, s.region, starts, goal)
                if on_the_way is None:
                    raise RefusedError(Refusal.WORK_REGION, violation)
        except RefusedError as refused:
            self.resolved_ok = False
            self._counters.refusals[refused.refusal] += 1
            out.append(TargetRefused(refused.refusal, refused.text))
            return
        # only a goal on the target itself counts as on the target (for a grab that waits)
        self.resolved_ok = on_the_way is None
        if on_the_way is not None:
            goal, speeds, rounding = on_the_way  # the way step_toward checked
            self._counters.refusals[Refusal.WORK_REGION] += 1
            going = "stepping round it" if rounding else "going part of the way"
            out.append(TargetRefused(Refusal.WORK_REGION, f"{violation}; {going}"))
        if hold.frozen_reason:
            out.append(StatusText(Severity.NOTICE, f"hold resumed after {hold.frozen_reason}"))
            hold.frozen_reason = ""
        last = session.goal_q
        if last is not None and within_half_tick(last, goal):
            return  # the servos could not tell the difference: spare the wire
        session.send(goal, speeds, MagnetAction.KEEP, HOLD_OWNER)

    def _freeze(self, hold: Hold, reason: str, out: list[OutputEvent]) -> None:
        self.resolved_ok = False
        if hold.frozen_reason != reason:
            hold.frozen_reason = reason
            out.append(StatusText(Severity.WARNING, f"hold frozen: {reason}"))

    def _choose(self, target_arm: Vec3, gravity: Vec3) -> Choice:
        s = self.settings
        choice = choose_solution(
            s.arm, s.region, target_arm, self._session.current_goal(), gravity, s.phi_tie_rad
        )
        refused = choice_refusal(choice)
        if refused is not None:
            raise RefusedError(refused[0], choice.reason)
        return choice

    def _intercept_point(
        self, now: float, ahead_s: float, estimate: AttitudeEstimate
    ) -> tuple[Vec3, Vec3] | None:
        """Where the tracked target will be, in the arm frame, when the arm gets there (each
        point of its path against the vehicle dead-reckoned to the same moment), and gravity
        there."""
        vehicle = self._vehicle
        t_vehicle = vehicle.clock.to_vehicle(now + ahead_s)
        if t_vehicle is None:
            return None
        hold = self.hold
        assert hold is not None
        s = self.settings
        start = self._session.current_q()
        later_s = ahead_s - s.actuation_delay_s  # the vehicle then (``to_arm_with``)
        gravity = gravity_in_arm(estimate.roll, estimate.pitch, s.mount)
        tracker = self.track
        in_frame = self._in_hold_frame

        def in_arm(tracked: Vec3, tau: float) -> Vec3 | None:
            try:
                return vehicle.to_arm_with(
                    estimate, now, hold.frame, in_frame(tracked), later_s + tau
                )[0]
            except RefusedError:
                return None

        def predict(tau: float) -> Vec3 | None:
            predicted = tracker.predict(t_vehicle + tau)
            return None if predicted is None else in_arm(predicted.position, tau)

        def travel_time(target_arm: Vec3) -> float:
            try:
                choice = choose_solution(s.arm, s.region, target_arm, start, gravity, s.phi_tie_rad)
            except InvalidInputError:
                return math.inf
            best = choice.solution
            return math.inf if best is None else best.travel_s

        meet = earliest_meeting(predict, travel_time)
        if meet is None:  # no point of its path in reach: the target now, refused as it is
            now_point = predict(0.0)
            return None if now_point is None else (now_point, gravity)
        # when to meet, by the constant-velocity path (cheap to scan); where, near the meeting,
        # by the model set, which averages a still object's fixes instead of following each one
        # (a deck: its wave)
        near_s, far_s = MODEL_SET_AIM_S
        by_model_set = min(1.0, max(0.0, (far_s - meet.tau_s) / (far_s - near_s)))
        settled = tracker.predict_motion(t_vehicle + meet.tau_s) if by_model_set else None
        aim = None if settled is None else in_arm(settled.position, meet.tau_s)
        if aim is None:
            return meet.point, gravity
        (cx, cy, cz), (mx, my, mz) = meet.point, aim
        w = by_model_set
        return (cx + w * (mx - cx), cy + w * (my - cy), cz + w * (mz - cz)), gravity

    def _in_hold_frame(self, tracked: Vec3) -> Vec3:
        """A point of the track in the intercept's frame: a LOCAL_NED track is kept in the frame
        the vehicle's velocity carries (``core.odometry``), the estimate's wander put back."""
        hold = self.hold
        if hold is None or hold.frame is not TargetFrame.LOCAL_NED:
            return tracked
        o = self._vehicle.wander.latest()
        return (tracked[0] + o[0], tracked[1] + o[1], tracked[2] + o[2])

    # ------------------------------------------------------------------ a grab on the target

    def _tracked_in_arm(
        self,
        now: float,
        estimate: AttitudeEstimate,
        ahead_s: float,
        later_s: float,
        motion: bool = True,
    ) -> Vec3 | None:
        """The intercept's target predicted ``ahead_s`` (s) from ``now``, in the arm frame
        (``to_arm_with``, the vehicle dead-reckoned ``later_s`` past when the arm acts), by the
        track's model set (``motion``) or its constant-velocity filter; None without an
        intercept, a track, the vehicle clock or a fresh position."""
        hold = self.hold
        t_vehicle = self._vehicle.clock.to_vehicle(now + ahead_s)
        if hold is None or not hold.intercept or t_vehicle is None:
            return None
        track = self.track
        predicted = track.predict_motion(t_vehicle) if motion else track.predict(t_vehicle)
        if predicted is None:
            return None
        try:
            return self._vehicle.to_arm_with(
                estimate, now, hold.frame, self._in_hold_frame(predicted.position), later_s
            )[0]
        except RefusedError:
            return None

    def on_target_now(self) -> bool:
        """Whether a waiting grab may magnetise: an intercept runs and its latest re-solve found
        a goal on the target itself, never only part of the way. The magnet comes on about
        ``GRAB_ON_AHEAD_S`` later wherever the arm is then, and the grab is judged while it stays
        on (an EPM that is on takes what it touches: ``RequestRunner._judge_grab``)."""
        return self.intercepting and self.resolved_ok and self._session.goal_q is not None

    def steadily_on_target(self, now: float) -> bool:
        """Whether the re-solves have found a grab on the target now (``on_target_now``), and
        for ``ON_TARGET_STEADY_S`` in all over the ``ON_TARGET_WINDOW_S`` up to ``now`` (s)."""
        since = self.on_target_since_s
        if not self.on_target_now() or since is None:
            return False
        start = now - ON_TARGET_WINDOW_S
        runs = sum(max(0.0, b - max(a, start)) for a, b in self._on_target_runs)
        return now - max(since, start) + runs >= ON_TARGET_STEADY_S

    def on_magnet_status(self, now: float, board: BoardStatus) -> None:
        """A board STATUS: where the magnet is, for ``contact``, while it is ON in an intercept;
        anything else forgets the contact."""
        if (
            board.magnet is MagnetState.ON
            and self.intercepting
            and all(math.isfinite(v) for v in board.joints_rad)
        ):
            self.contact.on_magnet(now, forward(self.settings.arm, board.joints_rad).end_effector)
        else:
            self.contact.clear()

    def grab_estimate(self, now: float, board: BoardStatus) -> GrabEstimate | None:
        """Where the magnet (measured joints) is against the object now, with the estimate's
        error (``core.grab``): by the fixes that kept with the magnet (``core.contact``: what a
        grab is judged by, ``held``), else by the target's track (a look, never a capture: its
        models do not predict an object the magnet carries, and judged at every STATUS it was
        over-confident); None when there is neither (no track, the intercept ended, attitude
        or position stale)."""
        estimate = self._vehicle.attitude_now(now)
        if estimate is None or not all(math.isfinite(v) for v in board.joints_rad):
            return None
        magnet = forward(self.settings.arm, board.joints_rad).end_effector
        hold = self.hold
        if hold is None or not hold.intercept:
            return None
        position_age = (
            max(0.0, now - self._vehicle.position_arrival_s)
            if hold.frame is TargetFrame.LOCAL_NED
            else 0.0
        )
        held = self._by_fixes(now, estimate, magnet, position_age)
        if held is not None:
            return held
        return self._by_track(now, estimate, magnet, position_age)

    def _by_track(
        self, now: float, estimate: AttitudeEstimate, magnet: Vec3, position_age_s: float
    ) -> GrabEstimate | None:
        """The magnet against the track's prediction for now."""
        t_vehicle = self._vehicle.clock.to_vehicle(now)
        predicted = None if t_vehicle is None else self.track.predict_motion(t_vehicle)
        # the vehicle where it is now, not where it will be when the arm acts
        target_arm = self._tracked_in_arm(now, estimate, 0.0, -self.settings.actuation_delay_s)
        if target_arm is None or predicted is None:
            return None
        variance = max(predicted.position_var) * predicted.noise_scale
        return _estimate(
            math.dist(magnet, target_arm), variance, target_arm, estimate, position_age_s, magnet
        )

    def _by_fixes(
        self, now: float, estimate: AttitudeEstimate, magnet: Vec3, position_age_s: float
    ) -> GrabEstimate | None:
        """The magnet against the offset the latest fixes kept from it (``core.contact``): their
        mean, with its error and the attitude's, the position's and the joints' as for the
        track."""
        held = self.contact.held_offset(now)
        if held is None:
            return None
        offset, offset_std = held
        variance = offset_std * offset_std
        return _estimate(
            math.hypot(*offset), variance, magnet, estimate, position_age_s, magnet, True
        )


def _estimate(
    miss_m: float,
    object_var_m2: float,
    lever_m: Vec3,
    estimate: AttitudeEstimate,
    position_age_s: float,
    magnet_m: Vec3,
    held: bool = False,
) -> GrabEstimate:
    """A grab estimate of ``miss_m`` (m): the object's variance (m^2) with the attitude's at
    ``lever_m``, the position's over its age and the joints' at the magnet (``core.grab``)."""
    sigma = estimate_error_m(
        object_var_m2,
        max(estimate.angle_var[0], estimate.angle_var[1]),
        estimate.angle_var[2],
        lever_m,
        position_age_s,
        math.hypot(*magnet_m),
    )
    p = capture_probability(miss_m, sigma, GRAB_CAPTURE_RADIUS_M)
    return GrabEstimate(miss_m, sigma, p, held)
