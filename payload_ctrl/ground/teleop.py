"""``payload-ctrl teleop --mavlink URL [--target SYS/COMP]``: jog the arm from the keyboard.

Keys (shown on screen)::

    w/s  +x/-x     a/d  -y/+y     e/q  up/down      f  body <-> level frame
    +/-  step x2 / /2             g  grab   r  release   p  park
    c  take control   C  release control   SPACE  STOP (always, at once)   Q  quit

It drives one arm: ``--target``, else the first gripper heard; another gripper heard is shown as
a warning and never takes its place. Each jog moves the target by the step in the chosen frame
(BODY_FRD or the level frame; up is -z in both) and sends MAV_CMD_PAYLOAD_MOVE; while a move is
in flight, the newest target waits and goes when it ends (the arm refuses a second move of the
same sender while one runs). A jog with no last target starts from the measured end effector:
in the level frame turned with the attitude the arm reports (no attitude: no level jog).
Commands are sent again until answered (:mod:`payload_ctrl.ground.retry`): a move or a take of
control without an answer times out on the screen; STOP is sent until it is answered. The screen
shows the arm and magnet state, who holds control, the link (HEARTBEAT age, packets lost), the
target, the attitude, each command's last answer and what is still waiting for one, and the last
refusal with its reason.

:class:`TeleopModel` is the sans-I/O part (keys and messages in, commands and screen text out);
:func:`run` puts it on a pymavlink link and a prompt_toolkit full-screen application.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import sys
import time
from dataclasses import dataclass, field
from typing import Any

from payload_ctrl.errors import InvalidInputError
from payload_ctrl.extras import require_extra
from payload_ctrl.ground.retry import CommandRetry, Send
from payload_ctrl.ground.view import (
    COMMAND_NAMES,
    ArmView,
    address_text,
    command_args,
    parse_address,
)
from payload_ctrl.mavlink.ids import MAV_CMD_DO_GRIPPER
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_CONTROL as CONTROL
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_MOVE as MOVE
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_STOP as STOP
from payload_ctrl.mavlink.url import check_mavlink_url
from payload_ctrl.vectors import Vec3

HELP = (
    "w/s +x/-x  a/d -y/+y  e/q up/down  f frame  +/- step  g grab  r release  p park",
    "c take control  C release control  SPACE STOP  Q quit",
)
JOG_KEYS = {
    "w": (1, 0, 0), "s": (-1, 0, 0), "d": (0, 1, 0), "a": (0, -1, 0),
    "q": (0, 0, 1), "e": (0, 0, -1),
}  # fmt: skip
"""Key -> unit step (x forward, y right, z down: FRD)."""
ACTION_KEYS = {
    "g": ("grab",), "r": ("release",), "p": ("park",), " ": ("stop",),
    "c": ("control", "take"), "C": ("control", "release"),
}  # fmt: skip
STEP_LIMITS_M = (0.001, 0.1)
"""Smallest and largest jog step (m)."""
SHOWN_ANSWERS = ((MOVE, "move"), (MAV_CMD_DO_GRIPPER, "magnet"), (STOP, "stop"),
                 (CONTROL, "control"))  # fmt: skip
"""The answers on the screen, in order."""

Command = tuple[int, tuple[float, ...]]


@dataclass
class TeleopModel:
    """Keys and messages in, commands out; what the screen shows (sans-I/O, times in s)."""

    view: ArmView = field(default_factory=ArmView)
    retry: CommandRetry = field(default_factory=CommandRetry)
    frame: str = "body"
    step_m: float = 0.01
    target: Vec3 | None = None
    """The last jog's point, in ``frame``; None: the next jog starts from the measured point."""
    waiting: Command | None = None
    """The newest jog, sent when the move in flight ends."""
    note: str = ""
    log: list[str] = field(default_factory=list)

    @property
    def moving(self) -> bool:
        """A MOVE is in flight (sent, not finally answered nor given up)."""
        return bool(self.retry.in_flight(MOVE))

    def key(self, now: float, key: str) -> list[Send]:
        """What a key press sends (possibly nothing)."""
        self.note = ""
        if key in JOG_KEYS:
            return self._jog(now, JOG_KEYS[key])
        if key == "f":
            self.frame = "level" if self.frame == "body" else "body"
            self.target = None  # restart from the measured point in the new frame
            return []
        if key in ("+", "-"):
            lo, hi = STEP_LIMITS_M
            self.step_m = min(hi, max(lo, self.step_m * (2.0 if key == "+" else 0.5)))
            return []
        action = ACTION_KEYS.get(key)
        if action is None:
            return []
        if action[0] in ("stop", "park"):
            self.waiting = None  # a stop or park is not followed by an old jog
            self.target = None  # nor is the next jog made from where the arm was going
        return self._send(now, command_args(*action))

    def _start(self) -> Vec3 | None:
        """Where a jog starts when there is no last target: the measured point in ``frame``."""
        if self.frame == "level":
            start = self.view.level_end_effector()
            if start is None:
                unknown = "attitude" if self.view.position_known() else "position"
                self.note = f"{unknown} unknown: no level jog (f: body frame)"
            return start
        if not self.view.position_known():
            self.note = "position unknown yet: no jog"
            return None
        return self.view.end_effector_m

    def _jog(self, now: float, unit: tuple[int, int, int]) -> list[Send]:
        start = self.target if self.target is not None else self._start()
        if start is None:
            return []
        x, y, z = (t + u * self.step_m for t, u in zip(start, unit, strict=True))
        self.target = (round(x, 4), round(y, 4), round(z, 4))
        command = command_args("move", *(f"{v:.4f}" for v in self.target), self.frame)
        if self.moving:
            self.waiting = command
            return []
        return self._send(now, command)

    def _send(self, now: float, command: Command) -> list[Send]:
        target = self.view.target
        if target is None:
            self.note = "no arm heard yet"
            return []
        return [self.retry.send(now, target, *command)]

    def absorb(self, now: float, msg: Any) -> list[Send]:
        """A message from the link: the view takes it; an answer may free the waiting jog."""
        heard = self.view.absorb(now, msg)
        if heard.line is not None and msg.get_type() != "STATUSTEXT":
            self.log.append(heard.line)
        answer = heard.answer
        if answer is None or self.view.target is None:
            return []
        ended = self.retry.answered(now, self.view.target, answer.command, answer.result)
        if not ended or answer.command != MOVE:
            return []
        if answer.result != 0:
            self.target = None  # refused or failed: jog on from where the arm is
        return self._next_jog(now)

    def _next_jog(self, now: float) -> list[Send]:
        waiting, self.waiting = self.waiting, None
        return [] if waiting is None else self._send(now, waiting)

    def tick(self, now: float) -> list[Send]:
        """Commands due again; a command that ran out of tries is shown."""
        sends, lapses = self.retry.due(now)
        for lapse in lapses:
            self.note = str(lapse)
            self.log.append(self.note)
            if lapse.command == MOVE:
                self.target = None  # where the arm went is unknown: jog from the measured point
                self.waiting = None
        return sends

    def screen(self, now: float) -> str:
        v = self.view
        age = "-" if v.last_heartbeat_s is None else f"{now - v.last_heartbeat_s:.1f} s"
        held = "nobody" if v.controller is None else address_text(v.controller)
        target = "-" if self.target is None else ", ".join(f"{t:+.3f}" for t in self.target)
        ee = ", ".join(f"{p:+.3f}" for p in v.end_effector_m)
        roll, pitch = v.attitude_rad
        attitude = (
            f"roll {math.degrees(roll):+.1f} pitch {math.degrees(pitch):+.1f} deg"
            if math.isfinite(roll) and math.isfinite(pitch)
            else "unknown"
        )
        answers = "  ".join(
            f"{name}: {v.answers[cmd]}" for cmd, name in SHOWN_ANSWERS if cmd in v.answers
        )
        flying = ", ".join(
            f"{COMMAND_NAMES.get(s.command, str(s.command))} (try {s.confirmation + 1})"
            for s in self.retry.in_flight()
        )
        others = f"WARNING other grippers heard, ignored: {v.others_text()}" if v.others else ""
        lines = [
            f"payload-ctrl teleop   arm {address_text(v.target)}",
            f"arm {v.arm_state}   magnet {v.magnet}   control {held}",
            f"link {'ok' if v.link_ok(now) else 'LOST'}   heartbeat {age}   lost {v.lost_text()}",
            f"frame {self.frame}   step {self.step_m * 1000:.0f} mm   target [{target}] m",
            f"end effector [{ee}] m (BODY_FRD)   attitude {attitude}",
            f"answers: {answers or '-'}",
            f"waiting for: {flying or '-'}",
            f"last refusal {v.last_refusal}: {v.last_reason or '-'}",
            others,
            self.note,
            *HELP,
            *self.log[-5:],
        ]
        return "\n".join(lines)


# ---------------------------------------------------------------- I/O


def _address_arg(text: str) -> tuple[int, int]:
    try:
        return parse_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _id_arg(text: str) -> int:
    value = int(text) if text.isascii() and text.isdigit() else 0
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f"{text!r} is not an id of 1-255")
    return value


def _mavlink_arg(text: str) -> str:
    try:
        return check_mavlink_url(text)
    except InvalidInputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--mavlink",
        required=True,
        type=_mavlink_arg,
        help="pymavlink connection (udpout:HOST:PORT)",
    )
    parser.add_argument(
        "--target", type=_address_arg, help="the arm, SYS/COMP (default: the first gripper heard)"
    )
    parser.add_argument("--sysid", type=_id_arg, default=255, help="our system id (1-255)")
    parser.add_argument("--compid", type=_id_arg, default=191, help="our component id (1-255)")


def run(args: argparse.Namespace) -> int:
    """The terminal UI until Q (or Ctrl-C); 0 on a normal exit. InvalidInputError, before
    anything is opened, when standard input or output is not a terminal (a keyboard UI would
    read end-of-file at once, or draw into a file)."""
    require_extra("teleop", "payload-ctrl teleop")
    for name, stream in (("input", sys.stdin), ("output", sys.stdout)):
        if stream is None or not stream.isatty():
            raise InvalidInputError(
                f"standard {name} is not a terminal: teleop is a keyboard UI; run it in a"
                " terminal (for a scripted session: python -m sitl_scripts.ground_station)"
            )
    os.environ["MAVLINK20"] = "1"  # mavutil picks the wire protocol from the environment
    from prompt_toolkit.application import Application
    from prompt_toolkit.key_binding import KeyBindings
    from prompt_toolkit.layout import Layout, Window
    from prompt_toolkit.layout.controls import FormattedTextControl
    from pymavlink import mavutil

    from payload_ctrl.ground.mavproxy import register_dialect

    try:
        link = mavutil.mavlink_connection(
            args.mavlink, source_system=args.sysid, source_component=args.compid, dialect="common"
        )
    except OSError as exc:
        raise InvalidInputError(f"--mavlink {args.mavlink}: {exc.strerror or exc}") from None
    register_dialect(mavutil.mavlink)
    link.mav.robust_parsing = True
    model = TeleopModel(ArmView(target=args.target, own=(args.sysid, args.compid)))

    def send(sends: list[Send]) -> None:
        for s in sends:
            link.mav.command_long_send(*s.target, s.command, s.confirmation, *s.params)

    bindings = KeyBindings()

    @bindings.add("Q")
    @bindings.add("c-c")
    def _quit(event: Any) -> None:
        event.app.exit(result=0)

    @bindings.add("<any>")
    def _key(event: Any) -> None:
        send(model.key(time.monotonic(), event.data))

    control = FormattedTextControl(lambda: model.screen(time.monotonic()))
    app: Application[int] = Application(
        layout=Layout(Window(control)), key_bindings=bindings, full_screen=True
    )

    async def pump() -> None:
        next_heartbeat = 0.0
        while True:
            now = time.monotonic()
            if now >= next_heartbeat:
                link.mav.heartbeat_send(6, 8, 0, 0, 4)  # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID
                next_heartbeat = now + 1.0
            while (msg := link.recv_match(blocking=False)) is not None:
                send(model.absorb(now, msg))
            send(model.tick(now))
            app.invalidate()
            await asyncio.sleep(0.02)

    async def main() -> int:
        task = asyncio.ensure_future(pump())
        try:
            result = await app.run_async()
        finally:
            task.cancel()
        return int(result or 0)

    try:
        return asyncio.run(main())
    finally:
        link.close()
