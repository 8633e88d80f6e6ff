"""The core's session with the board: what it reports, whether it is trusted, and the commands
on their way to it.

``BoardSession`` owns the seq counter and the three seq-keyed structures (the owner of each
command still waiting in the scheduler, the scheduler's pending commands, the last command
released and not yet shown taken) and forgets a seq in all of them at once (:meth:`forget`). It
paces output through ``BoardScheduler``, re-sends a command not taken within ``resend_after_s``
while its owner still wants it, re-learns the board on its first STATUS, after a loss and on a
reboot, and trusts its servos only as ``IdentityTrust`` allows. Times in s (companion clock).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from payload_ctrl.core.events import (
    NO_SEQ,
    BoardCommandOut,
    BoardFlags,
    BoardIdentity,
    BoardRefusal,
    BoardStatus,
    MagnetAction,
    MagnetCommandOut,
    OutputEvent,
    Refusal,
    Severity,
    StatusText,
)
from payload_ctrl.core.identity import IdentityTrust, firmware_text
from payload_ctrl.core.refusals import Counters, RefusedError
from payload_ctrl.core.scheduler import BoardScheduler
from payload_ctrl.core.settings import ControllerSettings
from payload_ctrl.kinematics.arm import TICK_RAD, ArmModel
from payload_ctrl.kinematics.path import in_speed_units, servo_goal
from payload_ctrl.kinematics.starts import Turning, WayStarts
from payload_ctrl.vectors import Vec3

TURNING_UNKNOWN = "the servos turn to a goal from before this controller started: moves wait"
"""Why nothing moves while ``BoardSession.turning_unknown``: the way from where they may be
cannot be checked without the goal."""
SEQ_MODULO = NO_SEQ
"""Command sequence numbers run 0..0xFFFE (0xFFFF means none on the board protocol)."""
HOLD_OWNER = -1
STOP_OWNER = -2
"""Owners of board commands that no request id names: the hold, and a stop."""

BoardCommand = BoardCommandOut | MagnetCommandOut
RELEASED_KEPT = 8
"""Most commands remembered as released and not behind the board (``BoardSession.way_starts``):
a healthy board shows one taken in each 20 Hz STATUS; a board that shows none taken in 8 holds
the oldest goals to no check (and is re-sent to, then lost, meanwhile)."""


def board_fault(board: BoardStatus) -> str:
    """Why the board's own report is a fault (servo errors, a servo silent), or '' if none."""
    e1, e2, e3 = board.servo_errors
    if e1 or e2 or e3:
        return f"servo errors {list(board.servo_errors)}"
    if board.flags & BoardFlags.SERVO_SHUTDOWN:
        return "a servo's alarm shutdown left it without torque"
    q1, q2, q3 = board.joints_rad
    finite = math.isfinite
    if board.flags & BoardFlags.SERVO_TIMEOUT or not (finite(q1) and finite(q2) and finite(q3)):
        return "a servo does not answer"
    return ""


@dataclass(slots=True)
class _Unacked:
    """The last command released to the board, until a STATUS shows it taken (``last_seq``)."""

    command: BoardCommand
    owner: int
    """The request id that wanted it, or HOLD_OWNER / STOP_OWNER."""
    sent_s: float
    resends: int = 0


class BoardSession:
    """The board as reported, trusted and commanded (sans-I/O)."""

    def __init__(self, settings: ControllerSettings, counters: Counters) -> None:
        self.settings = settings
        self._counters = counters
        self.scheduler = BoardScheduler(settings.command_frame_bytes, settings.baud)
        self._wire_settings = (settings.command_frame_bytes, settings.baud)
        self.board: BoardStatus | None = None
        """The board's latest STATUS."""
        self.arrival_s = -math.inf
        self.lost = False
        """No STATUS for ``board_timeout_s`` since the last one."""
        joints = settings.arm.joints
        self.trust = IdentityTrust(
            (joints[0].servo_id, joints[1].servo_id, joints[2].servo_id),
            settings.allow_firmware_without_info,
        )
        """Whether the board's INFO confirms its servos are the arm's (fails closed)."""
        self.goal_q: Vec3 | None = None
        """The last goal sent (None: the board's goal is not known to be ours)."""
        self._seq = 0
        self._owners: dict[int, int] = {}
        """Who wanted each command still in the scheduler, by seq."""
        self._unacked: _Unacked | None = None
        self.turning_unknown = False
        """Whether the servos may be turning to a goal not known: seen turning (or a servo
        silent) at the first STATUS, a goal this controller did not send (it restarted while
        the board was mid-move), or more than ``RELEASED_KEPT`` commands not shown taken.
        Nothing moves until they stand."""
        self._in_play: list[tuple[int, Vec3 | None, Vec3 | None]] = []
        """(seq, arm goal or None for a magnet command, its speeds or None when not known) of
        the commands released, oldest first, from the last arm goal the board showed taken on;
        after a reboot, the park pose the firmware turns to (seq NO_SEQ, what its STATUS then
        shows)."""

    # ------------------------------------------------------------------ settings

    def reconfigure(self, settings: ControllerSettings) -> None:
        """Take new settings: a new calibration re-reads the measured joints and the goal from
        the same servo ticks; a new wire rate gets a scheduler that keeps the pending commands."""
        old = self.scheduler
        old_arm = self.settings.arm
        self.settings = settings
        if _tick_mapping(settings.arm) != _tick_mapping(old_arm):
            if self.goal_q is not None:
                self.goal_q = _recalibrated(self.goal_q, old_arm, settings.arm)
            self._in_play = [
                (seq, None if goal is None else _recalibrated(goal, old_arm, settings.arm), speeds)
                for seq, goal, speeds in self._in_play
            ]
            board = self.board
            if board is not None:
                joints = _recalibrated(board.joints_rad, old_arm, settings.arm)
                self.board = replace(board, joints_rad=joints)
        if (settings.command_frame_bytes, settings.baud) != (
            self._wire_settings[0],
            self._wire_settings[1],
        ):
            self.scheduler = BoardScheduler(settings.command_frame_bytes, settings.baud)
            if old.pending is not None:
                self.scheduler.submit(old.pending)
            if old.pending_magnet is not None:
                self.scheduler.submit_magnet(old.pending_magnet)
        self._wire_settings = (settings.command_frame_bytes, settings.baud)

    # ------------------------------------------------------------------ what the board is

    def fault(self, board: BoardStatus) -> str:
        """Why the board may not be moved: its STATUS (``board_fault``), or servos not confirmed
        the arm's (before the first INFO too: then the arm is still booting)."""
        return board_fault(board) or self.trust.fault(board)

    def movable(self) -> BoardStatus | None:
        """The latest STATUS when the board is live and reports no fault, else None."""
        board = self.board
        if board is None or self.lost or self.fault(board):
            return None
        return board

    def require_board(self) -> None:
        """Raise ``RefusedError`` unless the board may be given a new request now."""
        board = self.board
        if board is None:
            raise RefusedError(Refusal.BOARD_FAULT, "no board status yet")
        if self.lost:
            raise RefusedError(Refusal.BOARD_FAULT, "board status lost")
        why = self.fault(board)
        if self.trust.waiting:
            raise RefusedError(Refusal.BUSY, why)
        if why:
            raise RefusedError(Refusal.BOARD_FAULT, why)
        if board.flags & BoardFlags.PARKING:
            raise RefusedError(Refusal.BUSY, "the board is parking after its boot")
        if self.turning_unknown:
            raise RefusedError(Refusal.BUSY, TURNING_UNKNOWN)

    def current_q(self) -> Vec3:
        """Where the arm is (measured), else the park pose the firmware boots into."""
        return self.board.joints_rad if self.board is not None else self.settings.arm.park_rad

    def way_starts(self) -> WayStarts:
        """Where a new way may begin: the measured pose (``current_q``), and the goal ticks
        (``servo_goal``) and speeds of each arm goal the servos may be turning to since that
        STATUS was read (``path.way_violation`` checks from wherever they may be)."""
        arm = self.settings.arm
        turning = tuple(
            Turning(servo_goal(arm, goal), speeds)
            for _, goal, speeds in self._in_play
            if goal is not None
        )
        return WayStarts.for_arm(arm, self.current_q(), turning)

    def current_goal(self) -> Vec3:
        """The last goal sent, else where the arm is."""
        return self.goal_q if self.goal_q is not None else self.current_q()

    def waiting_for_wire(self) -> bool:
        """Whether a command waits in the scheduler."""
        return self.scheduler.pending is not None or self.scheduler.pending_magnet is not None

    # ------------------------------------------------------------------ board inputs

    def on_status(self, now: float, status: BoardStatus, out: list[OutputEvent]) -> bool:
        """Take a STATUS: liveness, trust, error onsets, re-learning. Returns whether the board
        rebooted (a new boot count)."""
        previous = self.board
        self.board = status
        self.arrival_s = now
        if self.lost:
            self.lost = False
            out.append(StatusText(Severity.NOTICE, "board status back"))
            self._relearn(status)
        self.trust.on_status(previous, status)
        before = previous.servo_errors if previous is not None else (0, 0, 0)
        self._counters.servo_error_onsets += sum(
            1 for was, now_ in zip(before, status.servo_errors, strict=True) if now_ and not was
        )
        if previous is None:
            out.append(StatusText(Severity.INFO, f"board up (boot {status.boot_count})"))
            self._relearn(status)
            # a silent servo reads Moving 0: it may be turning too
            if any(status.moving) or not _all_answering(status):
                self.turning_unknown = True
                out.append(StatusText(Severity.NOTICE, f"board: {TURNING_UNKNOWN}"))
            return False
        if status.boot_count != previous.boot_count:
            out.append(StatusText(Severity.WARNING, f"board rebooted (boot {status.boot_count})"))
            # The firmware parks at boot: the goal we knew is gone, the park pose is the one
            self._relearn(status)
            self._in_play = [(NO_SEQ, self.settings.arm.park_rad, None)]
            return True
        self._seen_taken(previous.last_seq, status)
        return False

    def _seen_taken(self, before: int, status: BoardStatus) -> None:
        """A STATUS shows command ``status.last_seq`` taken, and every one before it. The board
        reads its servos after writing each arm goal it takes (a poll follows the write), so
        they were read turning to the last arm goal shown taken or a later one: the goals
        before it are behind them. Shown again (``before``, the previous STATUS's seq) with
        every servo answering, none moving and no arm goal in flight (each released one shown
        taken or given up on), the servos stand where they were measured: no goal is left to
        turn to."""
        released = self._in_play
        seq = status.last_seq
        shown = self._shown(seq)
        if shown >= 0:
            goals = [k for k in range(shown + 1) if released[k][1] is not None]
            del released[: goals[-1] if goals else shown]
        # a silent servo reports no Moving bit: it is not seen at rest
        at_rest = _all_answering(status) and not any(status.moving)
        if before == seq and at_rest and not self.arm_goal_in_flight():
            released.clear()
            self.turning_unknown = False

    def arm_goal_in_flight(self) -> bool:
        """Whether an arm goal has gone out that no STATUS has shown taken yet (nor a refusal
        or a reboot ended, nor the re-sends given up on)."""
        if self._unacked is None:  # the last released was shown taken, or given up on
            return False
        board = self.board
        shown = self._shown(board.last_seq) if board is not None else -1
        return any(entry[1] is not None for entry in self._in_play[shown + 1 :])

    def _shown(self, seq: int) -> int:
        """Where command ``seq`` is among those in play (-1: not there)."""
        return next((k for k, entry in enumerate(self._in_play) if entry[0] == seq), -1)

    def status_fault(
        self, previous: BoardStatus | None, status: BoardStatus, out: list[OutputEvent]
    ) -> str:
        """Why ``status`` (the latest) may not be moved ("" if it may), said when it is news."""
        why = self.fault(status)
        news = previous is None or self.fault(previous) != why
        if why and news and (not self.trust.waiting or board_fault(status)):
            out.append(StatusText(Severity.ERROR, f"board fault: {why}"))
        return why

    def on_identity(self, identity: BoardIdentity, out: list[OutputEvent]) -> str:
        """Say what the board is when it changes; returns a fault it newly brings ("" if
        none): servos that are not the arm's, or not confirmed."""
        board, before = self.board, self.trust.identity
        was = self.fault(board) if board is not None else ""
        self.trust.on_identity(identity)
        if identity != before:
            ids = identity.servo_ids
            servos = f"; servo ids {ids[0]}, {ids[1]}, {ids[2]}" if identity.firmware else ""
            out.append(StatusText(Severity.INFO, f"board {firmware_text(identity)}{servos}"))
        why = self.fault(board) if board is not None else self.trust.fault(None)
        if why and why != was:
            out.append(StatusText(Severity.ERROR, f"board fault: {why}"))
            return why
        return ""

    def on_refusal(self, refusal: BoardRefusal, out: list[OutputEvent]) -> None:
        """The board refused command ``refusal.seq``: it is forgotten everywhere, its re-send
        still waiting for the wire too (that would go out and be tracked afresh)."""
        self._counters.board_refusals += 1
        self.forget(refusal.seq)
        self._in_play = [r for r in self._in_play if r[0] != refusal.seq]
        out.append(
            StatusText(
                Severity.WARNING, f"board refused command {refusal.seq}: reason {refusal.reason}"
            )
        )

    def check_lost(self, now: float, out: list[OutputEvent]) -> bool:
        """Judge the board lost when its STATUS is ``board_timeout_s`` late: nothing waiting is
        sent. Returns whether it was lost just now."""
        if self.board is None or self.lost or now - self.arrival_s <= self.settings.board_timeout_s:
            return False
        self.lost = True
        dropped = self.scheduler.drop_pending()
        self._owners.clear()
        self._unacked = None
        out.append(
            StatusText(
                Severity.CRITICAL,
                "board status lost: FAULT, nothing new is sent"
                + (" (a pending command was dropped)" if dropped else ""),
            )
        )
        return True

    def _relearn(self, status: BoardStatus) -> None:
        """Start again from what the board reports: the first STATUS, after a loss or a reboot.

        Nothing computed before is sent: pending and unacknowledged commands are forgotten, the
        goal is the measured pose, and the next seq follows the board's ``last_seq`` (a board
        that took seq N from an earlier run would read a new N as a re-send). The goals the
        servos may be turning to are kept: the firmware has no command watchdog, so after a
        loss they go on to the last goal they took (a reboot replaces them with the park pose).
        """
        self.scheduler.drop_pending()
        self._owners.clear()
        self._unacked = None
        self.goal_q = None
        if status.last_seq != NO_SEQ:
            self._seq = (status.last_seq + 1) % SEQ_MODULO

    # ------------------------------------------------------------------ commands

    def send(self, q: Vec3, speeds: Vec3, magnet: MagnetAction, owner: int) -> int:
        """Queue an arm command for ``owner``; it is the goal from now. Returns its seq."""
        seq = self._next_seq(owner)
        self.goal_q = q
        self.scheduler.submit(BoardCommandOut(seq, q, speeds, magnet))
        return seq

    def send_magnet(self, action: MagnetAction, owner: int) -> int:
        """Queue a magnet action for ``owner`` in its own slot. Returns its seq."""
        seq = self._next_seq(owner)
        self.scheduler.submit_magnet(MagnetCommandOut(seq, action))
        return seq

    def _next_seq(self, owner: int) -> int:
        seq = self._seq
        self._seq = (seq + 1) % SEQ_MODULO
        self._owners[seq] = owner
        return seq

    def forget(self, seq: int) -> None:
        """Forget command ``seq`` everywhere: waiting for the wire, its owner, its re-send."""
        self.scheduler.discard(seq)
        self._owners.pop(seq, None)
        if self._unacked is not None and self._unacked.command.seq == seq:
            self._unacked = None

    def forget_owner(self, owner: int) -> None:
        """Forget every frame ``owner`` still has waiting for the wire, and its re-send."""
        for seq in [seq for seq, o in self._owners.items() if o == owner]:
            self.forget(seq)
        if self._unacked is not None and self._unacked.owner == owner:
            self.forget(self._unacked.command.seq)

    def poll(self, now: float) -> BoardCommand | None:
        """The command the wire takes now (tracked until a STATUS shows it taken), if any;
        nothing while the board is lost."""
        if self.lost:
            return None
        command = self.scheduler.poll(now)
        if command is not None:
            self._released(now, command)
        return command

    def _released(self, now: float, command: BoardCommand) -> None:
        """Track the command going out now until a STATUS shows it taken."""
        owner = self._owners.pop(command.seq, STOP_OWNER)
        # only what still waits in the scheduler keeps an owner (replaced ones never go out)
        waiting = {c.seq for c in (self.scheduler.pending, self.scheduler.pending_magnet) if c}
        if len(self._owners) > len(waiting):
            self._owners = {seq: o for seq, o in self._owners.items() if seq in waiting}
        unacked = self._unacked
        if unacked is not None and unacked.command.seq == command.seq:
            unacked.sent_s = now  # a re-send: its count goes on
            return
        self._unacked = _Unacked(command, owner, now)
        if isinstance(command, BoardCommandOut):
            sent = command.speeds_rad_s
            speeds = (in_speed_units(sent[0]), in_speed_units(sent[1]), in_speed_units(sent[2]))
            self._in_play.append((command.seq, command.joints_rad, speeds))
        else:
            self._in_play.append((command.seq, None, None))
        if len(self._in_play) > RELEASED_KEPT:
            # the goal the servos turn to may be among those forgotten: known again at rest
            del self._in_play[:-RELEASED_KEPT]
            self.turning_unknown = True

    def check_taken(
        self,
        now: float,
        status: BoardStatus,
        owner_live: Callable[[int], bool],
        out: list[OutputEvent],
    ) -> None:
        """Clear the unacknowledged command the STATUS shows taken; re-send it when due and
        still wanted (``owner_live`` says its owner wants it, and no newer command was issued),
        with the same seq."""
        unacked = self._unacked
        if unacked is None:
            return
        command = unacked.command
        if status.last_seq == command.seq:
            self._unacked = None
            return
        if now - unacked.sent_s < self.settings.resend_after_s:
            return
        if not self._still_wanted(unacked, owner_live):
            self._give_up(unacked)
            return
        if unacked.resends >= self.settings.max_resends:
            self._give_up(unacked)
            out.append(
                StatusText(
                    Severity.WARNING,
                    f"board did not take command {command.seq} after {unacked.resends} re-sends",
                )
            )
            return
        unacked.resends += 1
        unacked.sent_s = now  # not re-sent again before this one had its time
        self._counters.resent += 1
        self._owners[command.seq] = unacked.owner
        if isinstance(command, MagnetCommandOut):
            self.scheduler.submit_magnet(command)
        else:
            self.scheduler.submit(command)
        out.append(
            StatusText(
                Severity.NOTICE,
                f"board did not take command {command.seq}: re-sent ({unacked.resends} of"
                f" {self.settings.max_resends})",
            )
        )

    def _give_up(self, unacked: _Unacked) -> None:
        """Stop tracking a command the board never took; if it was the last goal, the board
        never had that goal: the next one wanted goes out even when it is the same."""
        self._unacked = None
        command = unacked.command
        if isinstance(command, BoardCommandOut) and self.goal_q == command.joints_rad:
            self.goal_q = None

    def _still_wanted(self, unacked: _Unacked, owner_live: Callable[[int], bool]) -> bool:
        """Whether the command is the newest one issued and its owner still wants it (never while
        the board reports a fault: nothing new would be sent then)."""
        if (self._seq - 1) % SEQ_MODULO != unacked.command.seq:
            return False  # a newer command supersedes it
        board = self.board
        if board is None or self.fault(board):
            return False
        return owner_live(unacked.owner)

    def next_due_s(self, due: float, after_s: float) -> float:
        """``due`` or earlier: the board-status timeout (``after_s`` past it) and the pending
        command's wire slot."""
        if self.board is not None and not self.lost:
            due = min(due, self.arrival_s + self.settings.board_timeout_s + after_s)
        pending = self.scheduler.next_due_s()
        if pending is not None:
            due = min(due, pending)
        return due


def _tick_mapping(arm: ArmModel) -> tuple[tuple[float, int], ...]:
    """What turns joint angles into servo ticks: each joint's zero tick and sign."""
    return tuple((j.zero_tick, j.sign) for j in arm.joints)


def _all_answering(status: BoardStatus) -> bool:
    """Whether every servo answered the poll ``status`` shows (finite joints, no timeout)."""
    q1, q2, q3 = status.joints_rad
    return math.isfinite(q1 + q2 + q3) and not status.flags & BoardFlags.SERVO_TIMEOUT


def _recalibrated(q: Vec3, old: ArmModel, new: ArmModel) -> Vec3:
    """Joint angles ``q`` under ``old``'s calibration, re-read under ``new``'s (same ticks)."""
    out = []
    for angle, a, b in zip(q, old.joints, new.joints, strict=True):
        tick = a.zero_tick + a.sign * angle / TICK_RAD
        out.append(b.tick_to_angle(tick))
    return (out[0], out[1], out[2])
