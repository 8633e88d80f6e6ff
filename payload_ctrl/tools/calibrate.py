"""``payload-ctrl calibrate --config FILE``: each joint's zero tick and direction, by jogging.

The reference is the thesis geometry's zero pose, each joint at 0 (docs/kinematics.md: FK(0, 0, 0)
is the arm stretched forward, level with the base): joint 1 pointing forward along the vehicle's X,
link 2 level, link 3 in line with link 2. For each joint the operator jogs its servo, a few ticks at
a time, until the mechanism is at the reference, and types ``set``; the tool then jogs 20 ticks
(towards the middle of the joint's travel) and asks whether the joint turned in its positive sense
(J1: towards the right, J2 and J3: the link's tip down), which gives the direction. A jog moves the
servo's goal (the others hold theirs) and ends once the servo has stopped within its compliance band
of it: a joint that gravity loads settles off its goal tick (``settle_band_ticks``). The zero ticks
and directions are saved to the configuration file, checked as a whole first (a calibration that
leaves the parking pose outside the servo range is refused and nothing is saved); only those values
change, the rest of the file stays as written and the previous file is kept as ``.bak``.

Safety: it refuses to start while the vehicle is armed (and stops if it becomes armed), or when no
autopilot is heard unless ``--no-autopilot`` says there is none on the bench. Before the first jog
it sends the board a LIMIT: every servo's Torque Limit (RAM) to ``--max-load-pct`` + 10 points
(at least 20 %, which still holds the arm) and its speed capped at ``--speed-rpm`` (default 1 rpm,
at most 5); a board that refuses it (a firmware older than 1.1.0) is not jogged. Jogs stop where
they are when a servo's load exceeds ``--max-load-pct``. The limits are lifted again when the
session ends, whatever ends it (done, quit, an error, Ctrl-C); the board forgets them at a reset
anyway. The board's own travel-limit check still applies to every jog. Commands are read line by
line from standard input, so a session can be scripted.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from payload_ctrl.app.preflight import MavlinkListener, controllers_holding, vehicle_armed
from payload_ctrl.app.wiring import board_link
from payload_ctrl.board.convert import info_unknown, speed_units
from payload_ctrl.board.link import BoardLink
from payload_ctrl.board.protocol import (
    FULL_TORQUE,
    MAX_SEQ,
    MIN_TORQUE_LIMIT,
    NO_POSITION,
    ArmCommand,
    Command,
    LimitCommand,
    MsgId,
    RefusalReason,
    StatusBits,
)
from payload_ctrl.board.reports import RefusalReport, StatusReport
from payload_ctrl.config import Config, config_with, load_config
from payload_ctrl.config.edit import update_config_file
from payload_ctrl.errors import ConfigError, InvalidInputError
from payload_ctrl.tools.args import add_link_arguments, number
from payload_ctrl.tools.run import endpoints_of

PROBE_TICKS = 20
"""How far the direction probe jogs from the reference (ticks, about 6 degrees)."""
MAX_JOG_TICKS = 50
"""The largest single jog (ticks, about 15 degrees)."""
COMPLIANCE_MARGIN_TICKS = 1
"""The AX-12A's Compliance Margin as shipped (RAM 26/27): no torque this near the goal (ticks)."""
COMPLIANCE_SLOPE_TICKS = 32
"""Its Compliance Slope as shipped (RAM 28/29): the torque rises to the maximum across this many
ticks past the margin (e-Manual, AX-12A control table; the board writes neither)."""
SETTLED_REPORTS = 3
"""A jog has ended when this many STATUS in a row (20 a second) show the servo stopped (Moving 0)
on one tick."""
TORQUE_MARGIN_PCT = 10.0
"""The torque limit while jogging is the load at which a jog stops plus this (% of the maximum):
a blocked servo then reads its limit, above the stop, instead of pushing at full torque."""
REFERENCE = (
    "joint 1 (base): the arm points straight forward, along the vehicle's X axis",
    "joint 2 (shoulder): link 2 is level (parallel to the base plate)",
    "joint 3 (elbow): link 3 is in line with link 2",
)
POSITIVE = (
    "towards the vehicle's right (clockwise seen from above)",
    "the tip of link 2 down",
    "the tip of link 3 down (relative to link 2)",
)
EXIT_OK = 0
EXIT_NOT_SAVED = 1
EXIT_REFUSED = 2


class CalibrationError(InvalidInputError):
    """Calibration cannot go on (armed vehicle, board lost, refused jog); nothing is saved."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``calibrate`` sub-command's options."""
    add_link_arguments(parser, listen_default_s=2.0)
    parser.add_argument(
        "--joint",
        type=int,
        choices=(1, 2, 3),
        action="append",
        help="calibrate only this joint (repeatable; default all three)",
    )
    parser.add_argument(
        "--speed-rpm",
        type=number(0.111, 5.0, "rpm"),
        default=1.0,
        help="jog speed (rpm, at most 5)",
    )
    parser.add_argument(
        "--max-load-pct",
        type=number(5.0, 60.0, "%"),
        default=30.0,
        help="stop a jog when a servo's load exceeds this (%% of its maximum torque)",
    )
    parser.add_argument(
        "--no-autopilot",
        action="store_true",
        help="there is no autopilot on this bench (else one must be heard, disarmed)",
    )


@dataclass(frozen=True, slots=True)
class JointCalibration:
    """A joint's calibration: the servo tick at joint angle 0, and +1 or -1."""

    zero_tick: float
    sign: int


def calibration_of(
    reference_tick: int, probe_ticks: int, turned_positive: bool
) -> JointCalibration:
    """The calibration from the tick at the reference and the direction probe: the servo moved
    ``probe_ticks`` (signed) and the joint turned in its positive sense or not."""
    if probe_ticks == 0:
        raise ValueError("the direction probe must move the servo")
    servo_up = probe_ticks > 0
    return JointCalibration(float(reference_tick), 1 if servo_up == turned_positive else -1)


def probe_ticks(reference_tick: int, window: tuple[int, int]) -> int:
    """The direction probe from ``reference_tick`` (signed ticks): towards the middle of the
    joint's travel ``window`` (low, high ticks: the board's table matches the configuration's),
    so it never asks for a goal the board refuses (joint 2's travel starts at its zero)."""
    low, high = window
    return PROBE_TICKS if reference_tick <= math.ceil((low + high) / 2) else -PROBE_TICKS


def jog_torque_limit(max_load_pct: float) -> int:
    """The servos' Torque Limit while jogging (0..1023) for a jog that stops above
    ``max_load_pct`` (%): that plus TORQUE_MARGIN_PCT, at least MIN_TORQUE_LIMIT."""
    wanted = round((max_load_pct + TORQUE_MARGIN_PCT) / 100.0 * FULL_TORQUE)
    return max(MIN_TORQUE_LIMIT, min(FULL_TORQUE, wanted))


def settle_band_ticks(torque_limit: int) -> int:
    """How far from its goal a servo under Torque Limit ``torque_limit`` (0..1023) stops when a
    load holds it (ticks): the AX-12A gives no torque inside its compliance margin and then more
    torque the farther off it stands, reaching the maximum a compliance slope further on, the
    output capped at Torque Limit (e-Manual: Compliance Margin, Compliance Slope, Torque Limit).
    A load the limit still holds leaves the horn at most margin + slope x limit off its goal:
    14 ticks (4 degrees) under calibrate's 40 %, where gravity loads joints 2 and 3."""
    return COMPLIANCE_MARGIN_TICKS + math.ceil(COMPLIANCE_SLOPE_TICKS * torque_limit / FULL_TORQUE)


def calibrated_config(config: Config, joints: dict[int, JointCalibration]) -> Config:
    """``config`` with the joints' zero ticks and signs; ConfigError when the whole refuses it."""
    base = config
    for n, cal in sorted(joints.items()):
        # the sign first, with a neutral zero tick, so no intermediate leaves the servo range
        base = config_with(base, f"arm.j{n}.zero_tick", 512.0)
        base = config_with(base, f"arm.j{n}.sign", cal.sign)
    for n, cal in sorted(joints.items()):
        base = config_with(base, f"arm.j{n}.zero_tick", cal.zero_tick)
    return base


class Jogger:
    """The board, one servo at a time, slowly, torque and speed limited, watching the load; and
    the vehicle's arming."""

    def __init__(
        self,
        board: BoardLink,
        listener: MavlinkListener | None,
        speed_rpm: float,
        max_load: float,
        out: TextIO,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.board = board
        self.listener = listener
        self.units = max(1, speed_units(speed_rpm * 2 * math.pi / 60.0))
        self.max_load_pm = max_load * 10.0
        self.torque_limit = jog_torque_limit(max_load)
        self.settle_ticks = settle_band_ticks(self.torque_limit)
        self.out = out
        self.clock = clock
        self.seq = 0
        self.status: StatusReport | None = None
        self.boot_count: int | None = None
        """The board's boot count when the limits were set: a reset forgets them."""
        self.reset_seen = False
        """The board reset since: the limits are gone (and so nothing is left to lift)."""
        self.goals: tuple[int, int, int] | None = None
        """The goal ticks last sent: a jog moves one of them, the others hold theirs (a loaded
        servo stands off its goal, so a goal taken from where it stands would walk it)."""

    def poll(self, watch_vehicle: bool = True) -> None:
        """Read the board and the vehicle; CalibrationError when the vehicle is armed (unless
        ``watch_vehicle`` is False) or the board refused a command."""
        for report in self.board.poll(self.clock()):
            if isinstance(report, StatusReport):
                if self.boot_count is not None and report.boot_count != self.boot_count:
                    self.reset_seen = True
                    raise CalibrationError(
                        "the board reset (its torque and speed limits are gone):"
                        " calibration stopped, nothing saved"
                    )
                self.status = report
            elif isinstance(report, RefusalReport) and not info_unknown(report):
                raise CalibrationError(_refusal_text(report))
        if self.listener is not None and watch_vehicle:
            self.listener.poll()
            if vehicle_armed(self.listener.seen):
                raise CalibrationError("the vehicle is armed: calibration stopped, nothing saved")

    def wait_status(self, timeout_s: float = 2.0, watch_vehicle: bool = True) -> StatusReport:
        """The next STATUS (the board sends 20 a second)."""
        self.status = None
        end = self.clock() + timeout_s
        while self.clock() < end:
            self.poll(watch_vehicle)
            if self.status is not None:
                return self.status
            time.sleep(0.005)
        raise CalibrationError(f"no STATUS from the board for {timeout_s:.1f} s")

    def start(self, status: StatusReport) -> None:
        """Number the commands after the board's ``last_seq`` (a board that took seq N from an
        earlier session would take a new N for a re-send) and limit torque and speed."""
        self.seq = status.last_seq % (MAX_SEQ + 1)
        self.boot_count = status.boot_count
        ticks = [servo.position_ticks for servo in status.servos]
        self.goals = (ticks[0], ticks[1], ticks[2])
        self.limit((self.torque_limit,) * 3, (self.units,) * 3)

    def limit(
        self, torque: tuple[int, ...], speed: tuple[int, ...], watch_vehicle: bool = True
    ) -> None:
        """Send a LIMIT and wait until the board has taken it; CalibrationError if it does not."""
        command = LimitCommand(
            self._next_seq(), (torque[0], torque[1], torque[2]), (speed[0], speed[1], speed[2])
        )
        self._taken(command, watch_vehicle)

    def unlimit(self) -> None:
        """Full torque and the board's own speed limits again (LIMIT with zeros)."""
        self.limit((0, 0, 0), (0, 0, 0), watch_vehicle=False)

    def _taken(self, command: Command, watch_vehicle: bool, timeout_s: float = 2.0) -> None:
        self.board.send(command, self.clock())
        end = self.clock() + timeout_s
        while (left := end - self.clock()) > 0.0:
            if self.wait_status(left, watch_vehicle).last_seq == self.seq:
                return
        raise CalibrationError(f"the board did not take command {self.seq} in {timeout_s:.1f} s")

    def _next_seq(self) -> int:
        self.seq = (self.seq + 1) % (MAX_SEQ + 1)
        return self.seq

    def ticks(self) -> tuple[int, int, int]:
        """Where the three servos are (ticks); CalibrationError when one does not answer."""
        s = self.wait_status()
        ticks = tuple(servo.position_ticks for servo in s.servos)
        if NO_POSITION in ticks or s.flags & StatusBits.SERVO_TIMEOUT:
            raise CalibrationError("a servo does not answer: check the bus and the ids")
        return (ticks[0], ticks[1], ticks[2])

    def jog(self, joint: int, delta: int, timeout_s: float = 10.0) -> int:
        """Move servo ``joint``'s goal (1..3) by ``delta`` ticks, the others held at theirs;
        where it stopped (ticks).

        The jog has ended when the servo has stopped (Moving 0, the same tick for SETTLED_REPORTS
        reports) within its compliance band of the goal (``settle_band_ticks``): a loaded joint
        settles off its goal tick, as a real AX-12A does. Stopped farther off, or still moving
        after ``timeout_s``: CalibrationError."""
        goals = list(self.goals if self.goals is not None else self.ticks())
        goal = min(1023, max(0, goals[joint - 1] + delta))
        goals[joint - 1] = goal
        self._send(goals)
        end = self.clock() + timeout_s
        still: list[int] = []
        while self.clock() < end:
            s = self.wait_status()
            servo = s.servos[joint - 1]
            if abs(servo.load) > self.max_load_pm:
                here = self.ticks()
                goals[joint - 1] = here[joint - 1]
                self._send(goals)
                self.out.write(
                    f"  load {abs(servo.load) / 10:.0f} % > {self.max_load_pm / 10:.0f} %:"
                    " stopped where it is (an end stop or a tight spot?)\n"
                )
                return here[joint - 1]
            stopped = not s.moving[joint - 1] and servo.position_ticks != NO_POSITION
            still = [*still, servo.position_ticks] if stopped else []
            if len(still) >= SETTLED_REPORTS and len(set(still[-SETTLED_REPORTS:])) == 1:
                off = servo.position_ticks - goal
                if abs(off) <= self.settle_ticks:
                    return servo.position_ticks
                raise CalibrationError(
                    f"servo {joint} stopped at tick {servo.position_ticks}, {off:+d} from its goal"
                    f" {goal}: more than its compliance band ({self.settle_ticks} ticks under the"
                    f" {self.torque_limit / FULL_TORQUE:.0%} torque limit)"
                )
        raise CalibrationError(f"servo {joint} still moving towards tick {goal}")

    def _send(self, goals: list[int]) -> None:
        self.goals = (goals[0], goals[1], goals[2])
        command = ArmCommand(self._next_seq(), self.goals, (self.units,) * 3)
        self.board.send(command, self.clock())


def _refusal_text(report: RefusalReport) -> str:
    """What a refusal of a calibration command means."""
    if report.reason == RefusalReason.UNKNOWN_ID and report.detail == MsgId.LIMIT:
        return (
            "the board has no torque and speed limits (LIMIT: firmware 1.1.0 or later):"
            " nothing was jogged; flash a newer firmware (make firmware)"
        )
    return f"the board refused command {report.seq} ({report.reason.name})"


def _ask(prompt: str, stdin: TextIO, out: TextIO) -> str:
    out.write(prompt)
    out.flush()
    line = stdin.readline()
    if not line:
        raise CalibrationError("input ended: nothing saved")
    return line.strip().lower()


def calibrate_joint(
    n: int, window: tuple[int, int], jog: Jogger, stdin: TextIO, out: TextIO
) -> JointCalibration | None:
    """Jog joint ``n`` to its reference, then probe its direction inside its travel ``window``
    (low, high ticks); None when skipped."""
    out.write(f"\njoint {n}: jog until {REFERENCE[n - 1]}\n")
    out.write(f"  +N / -N jog N ticks (1..{MAX_JOG_TICKS}); set: this is it; skip; quit\n")
    while True:
        answer = _ask(f"  tick {jog.ticks()[n - 1]} > ", stdin, out)
        if answer in ("quit", "q"):
            raise CalibrationError("quit: nothing saved")
        if answer == "skip":
            return None
        if answer == "set":
            break
        try:
            delta = int(answer)
        except ValueError:
            out.write("  ? +N, -N, set, skip or quit\n")
            continue
        if not 1 <= abs(delta) <= MAX_JOG_TICKS:
            out.write(f"  ? a jog is 1..{MAX_JOG_TICKS} ticks\n")
            continue
        jog.jog(n, delta)
    reference = jog.ticks()[n - 1]
    probe = probe_ticks(reference, window)
    moved = jog.jog(n, probe) - reference
    if moved == 0:
        raise CalibrationError(f"servo {n} did not move for the direction probe")
    while True:
        answer = _ask(f"  did joint {n} turn {POSITIVE[n - 1]}? [y/n] ", stdin, out)
        if answer in ("y", "n"):
            break
    jog.jog(n, -probe)
    cal = calibration_of(reference, moved, answer == "y")
    out.write(f"  joint {n}: zero tick {cal.zero_tick:.0f}, sign {cal.sign:+d}\n")
    return cal


def _session(
    jog: Jogger,
    first: StatusReport,
    windows: list[tuple[int, int]],
    args: argparse.Namespace,
    stdin: TextIO,
    out: TextIO,
) -> dict[int, JointCalibration]:
    """Limit the servos, calibrate the joints asked for (``windows``: their travel, low and high
    ticks), and lift the limits whatever happens (also when setting them failed half-way: a LIMIT
    taken but its STATUS late, Ctrl-C)."""
    try:
        jog.start(first)
        out.write(
            "Calibration: props off, the arm free to move; it may leave the work region.\n"
            f"Torque limited to {jog.torque_limit / FULL_TORQUE:.0%} and speed to"
            f" {args.speed_rpm:g} rpm (the board's LIMIT); jogs stop above"
            f" {args.max_load_pct:g} % load.\n"
        )
        found: dict[int, JointCalibration] = {}
        for n in sorted(set(args.joint or (1, 2, 3))):
            cal = calibrate_joint(n, windows[n - 1], jog, stdin, out)
            if cal is not None:
                found[n] = cal
        return found
    finally:
        try:
            if jog.reset_seen:
                out.write("The board's reset lifted the torque and speed limits.\n")
            else:
                jog.unlimit()
                out.write("Torque and speed limits lifted.\n")
        except (CalibrationError, OSError) as exc:
            out.write(f"limits not lifted ({exc}): the board lifts them at its next reset\n")


def run(args: argparse.Namespace, config_path: Path | None, stdin: TextIO, out: TextIO) -> int:
    """The calibration session; 0 saved, 1 nothing to save, 2 refused (one line on stderr)."""
    if config_path is None:
        raise InvalidInputError(
            "--config FILE is needed to save into (make one: payload-ctrl config --dump > FILE)"
        )
    config = load_config(config_path)
    endpoints = endpoints_of(config, args.mavlink, args.board, "")
    running = controllers_holding(endpoints.board_url)
    if running:
        raise CalibrationError(
            f"{endpoints.board_url} is open in a running controller (PID {running[0].pid}):"
            " stop it first (sudo systemctl stop payload-ctrl)"
        )
    listener = None
    if not args.no_autopilot:
        listener = MavlinkListener(endpoints.mavlink_url, config.mavlink.compid)
        seen = listener.listen(args.listen_s)
        if seen.open_error:
            raise CalibrationError(f"--mavlink: {seen.open_error}")
        armed = vehicle_armed(seen)
        if armed is None:
            listener.close()
            raise CalibrationError(
                f"no autopilot heard on {endpoints.mavlink_url} in {args.listen_s:g} s: cannot"
                " tell whether the vehicle is armed (--no-autopilot on a bench without one)"
            )
        if armed:
            listener.close()
            raise CalibrationError("the vehicle is armed: disarm it first")
    board = board_link(config, endpoints.board_url)
    try:
        if not board.open(time.monotonic()):
            raise CalibrationError(f"--board: cannot open {endpoints.board_url}")
        jog = Jogger(board, listener, args.speed_rpm, args.max_load_pct, out)
        first = jog.wait_status()
        if first.flags & StatusBits.PARKING:
            raise CalibrationError("the board is parking after its boot: try again in a moment")
        windows = [joint.tick_window for joint in config.to_arm_model().joints]
        found = _session(jog, first, windows, args, stdin, out)
    finally:
        board.close()
        if listener is not None:
            listener.close()
    if not found:
        out.write("nothing calibrated; the configuration is unchanged\n")
        return EXIT_NOT_SAVED
    try:
        new = calibrated_config(config, found)
    except ConfigError as exc:
        raise CalibrationError(f"not saved: {exc}") from None
    try:
        update_config_file(config_path, config, new)  # the user's file, only these values
    except OSError as exc:
        raise CalibrationError(f"not saved: {config_path}: {exc.strerror or exc}") from None
    except ConfigError as exc:
        raise CalibrationError(f"not saved: {exc}") from None
    saved = ", ".join(
        f"arm.j{n}.zero_tick = {c.zero_tick:.0f}, arm.j{n}.sign = {c.sign}"
        for n, c in found.items()
    )
    out.write(f"saved to {config_path}: {saved}\n")
    return EXIT_OK
