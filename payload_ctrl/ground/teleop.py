"""``payload-ctrl teleop --mavlink URL``: jog the arm from the keyboard, in a terminal UI.

Keys (shown on screen)::

    w/s  +x/-x     a/d  -y/+y     e/q  up/down      f  body <-> level frame
    +/-  step x2 / /2             g  grab   r  release   p  park
    c  take control   C  release control   SPACE  STOP (always, at once)   Q  quit

Each jog moves the target by the step in the chosen frame (BODY_FRD or the level frame; up is
-z in both) and sends MAV_CMD_PAYLOAD_MOVE; while a move runs, the newest target waits and goes
when it ends (the arm refuses a second move of the same sender while one runs). The screen shows
the arm and magnet state, who holds control, the link (HEARTBEAT age, packets lost), the target,
each command's last answer, and the last refusal with its reason.

:class:`TeleopModel` is the sans-I/O part (keys in, commands and screen text out); :func:`run`
puts it on a pymavlink link and a prompt_toolkit full-screen application.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import time
from dataclasses import dataclass, field
from typing import Any

from payload_ctrl.ground.view import RESULTS, ArmView, command_args, padded
from payload_ctrl.mavlink.ids import MAV_CMD_DO_GRIPPER
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_MOVE as MOVE
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_STOP as STOP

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

Command = tuple[int, tuple[float, ...]]


@dataclass
class TeleopModel:
    """Keys in, commands out; what the screen shows (sans-I/O, times in s passed in)."""

    view: ArmView = field(default_factory=ArmView)
    frame: str = "body"
    step_m: float = 0.01
    target: tuple[float, float, float] | None = None
    waiting: Command | None = None
    """The newest jog, sent when the running move ends."""
    moving: bool = False
    note: str = ""
    log: list[str] = field(default_factory=list)

    def key(self, key: str) -> list[Command]:
        """What a key press sends (possibly nothing)."""
        self.note = ""
        if key in JOG_KEYS:
            return self._jog(JOG_KEYS[key])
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
        return [command_args(*action)]

    def _jog(self, unit: tuple[int, int, int]) -> list[Command]:
        if self.target is None:
            ee = self.view.end_effector_m
            if not all(math.isfinite(v) for v in ee):
                self.note = "position unknown yet: no jog"
                return []
            self.target = ee
        x, y, z = (t + u * self.step_m for t, u in zip(self.target, unit, strict=True))
        self.target = (round(x, 4), round(y, 4), round(z, 4))
        command = command_args("move", *(f"{v:.4f}" for v in self.target), self.frame)
        if self.moving:
            self.waiting = command
            return []
        self.moving = True
        return [command]

    def answered(self, command: int, result: int) -> list[Command]:
        """A final answer arrived: send the waiting jog once the running move has ended."""
        if command == STOP:
            self.waiting = None
        if command != MOVE:
            return []
        self.moving = False
        if result != 0:
            self.target = None  # refused or failed: jog on from where the arm is
        waiting, self.waiting = self.waiting, None
        if waiting is None:
            return []
        self.moving = True
        return [waiting]

    def screen(self, now: float) -> str:
        v = self.view
        age = "-" if v.last_heartbeat_s is None else f"{now - v.last_heartbeat_s:.1f} s"
        held = "nobody" if v.controller is None else f"{v.controller[0]}/{v.controller[1]}"
        target = "-" if self.target is None else ", ".join(f"{t:+.3f}" for t in self.target)
        ee = ", ".join(f"{p:+.3f}" for p in v.end_effector_m)
        answers = "  ".join(
            f"{name}: {v.answers[cmd]}"
            for cmd, name in ((MOVE, "move"), (MAV_CMD_DO_GRIPPER, "magnet"), (STOP, "stop"))
            if cmd in v.answers
        )
        lines = [
            "payload-ctrl teleop",
            f"arm {v.arm_state}   magnet {v.magnet}   control {held}",
            f"link {'ok' if v.link_ok(now) else 'LOST'}   heartbeat {age}   lost {v.seq_gaps}",
            f"frame {self.frame}   step {self.step_m * 1000:.0f} mm   target [{target}] m",
            f"end effector [{ee}] m (BODY_FRD)",
            f"answers: {answers or '-'}",
            f"last refusal {v.last_refusal}: {v.last_reason or '-'}",
            self.note,
            *HELP,
            *self.log[-5:],
        ]
        return "\n".join(lines)


# ---------------------------------------------------------------- I/O


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mavlink", required=True, help="pymavlink connection (udpout:HOST:PORT)")
    parser.add_argument("--sysid", type=int, default=255, help="our system id (ground station)")
    parser.add_argument("--compid", type=int, default=191, help="our component id")


def run(args: argparse.Namespace) -> int:
    """The terminal UI until Q (or Ctrl-C); 0 on a normal exit."""
    os.environ["MAVLINK20"] = "1"  # mavutil picks the wire protocol from the environment
    from prompt_toolkit.application import Application
    from prompt_toolkit.key_binding import KeyBindings
    from prompt_toolkit.layout import Layout, Window
    from prompt_toolkit.layout.controls import FormattedTextControl
    from pymavlink import mavutil

    from payload_ctrl.ground.mavproxy import register_dialect

    link = mavutil.mavlink_connection(
        args.mavlink, source_system=args.sysid, source_component=args.compid, dialect="common"
    )
    register_dialect(mavutil.mavlink)
    link.mav.robust_parsing = True
    model = TeleopModel()

    def send(commands: list[Command]) -> None:
        target = model.view.target
        for command, params in commands:
            if target is None:
                model.note = "no arm heard yet"
                return
            link.mav.command_long_send(target[0], target[1], command, 0, *padded(params))

    bindings = KeyBindings()

    @bindings.add("Q")
    @bindings.add("c-c")
    def _quit(event: Any) -> None:
        event.app.exit(result=0)

    @bindings.add("<any>")
    def _key(event: Any) -> None:
        send(model.key(event.data))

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
                line = model.view.absorb(now, msg)
                if msg.get_type() == "COMMAND_ACK" and model.view.target is not None:
                    answer = model.view.answers.get(msg.command)
                    if answer is not None and answer.final:
                        send(model.answered(msg.command, msg.result))
                        model.log.append(f"{line or RESULTS.get(msg.result, msg.result)}")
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
