"""What a ground station knows of the arm, from the MAVLink messages it hears (sans-I/O).

:class:`ArmView` takes decoded pymavlink messages (anything with ``get_type()``,
``get_srcSystem()``, ``get_srcComponent()`` and the fields as attributes) with the time they
arrived, and keeps the arm's address, state, magnet, controller, the last answer to each command
with its reason, the last refusal, long STATUSTEXTs joined from their chunks, and the link's
health. It reads the dialect's PAYLOAD_ARM_STATUS on direct links and the standard mirror
(NAMED_VALUE_INT ``PC_STATE`` / ``PC_CTRL``) through an autopilot. :func:`command_args` builds the
COMMAND_LONG for each user action, so the MAVProxy module and the teleop UI send the same.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from payload_ctrl.mavlink.ids import (
    MAV_AUTOPILOT_INVALID,
    MAV_CMD_DO_GRIPPER,
    MAV_TYPE_GRIPPER,
)
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_CONTROL as CONTROL
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_HOLD as HOLD
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_MOVE as MOVE
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_PARK as PARK
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_STOP as STOP

FRAMES = {"body": 12, "level": 20, "ned": 1}
"""User frame names -> PAYLOAD_FRAME numbers (BODY_FRD, the level frame, LOCAL_NED)."""
COMMAND_NAMES = {
    MOVE: "move", HOLD: "hold", PARK: "park", STOP: "stop", CONTROL: "control",
    MAV_CMD_DO_GRIPPER: "magnet",
}  # fmt: skip
ARM_STATES = ("BOOTING", "PARKED", "IDLE", "MOVING", "HOLDING", "FAULT")
MAGNET_STATES = ("OFF", "MAGNETISING", "ON", "DEMAGNETISING", "UNKNOWN")
REFUSALS = (
    "NONE", "NOT_FINITE", "OUT_OF_RANGE", "UNKNOWN_FRAME", "OUT_OF_REACH", "JOINT_LIMIT",
    "WORK_REGION", "STALE_ATTITUDE", "TILT_LIMIT", "NO_POSITION", "BOARD_FAULT",
    "BOARD_REFUSED", "NOT_IN_CONTROL", "BUSY", "TIMEOUT", "MISSED",
)  # fmt: skip
"""PAYLOAD_REFUSAL names by value (the dialect's, also carried in COMMAND_ACK result_param2)."""
RESULTS = {
    0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
    5: "IN_PROGRESS", 6: "CANCELLED", 10: "NOT_IN_CONTROL",
}  # fmt: skip
LINK_LOST_S = 3.0
"""No arm HEARTBEAT for this long (s): the link is shown as lost."""


def _name(names: tuple[str, ...], value: int) -> str:
    return names[value] if 0 <= value < len(names) else str(value)


@dataclass
class Answer:
    """The latest COMMAND_ACK for one command: MAV_RESULT, progress, reason (PAYLOAD_REFUSAL)."""

    result: int
    progress: int
    reason: int
    at_s: float

    @property
    def final(self) -> bool:
        return self.result != 5

    def __str__(self) -> str:
        text = RESULTS.get(self.result, str(self.result))
        if self.result == 5:
            text += "" if self.progress == 255 else f" {self.progress}%"
        elif self.reason:
            text += f" ({_name(REFUSALS, self.reason)})"
        return text


@dataclass
class ArmView:
    """The arm as heard by a ground station (times in s, monotonic, passed in)."""

    target: tuple[int, int] | None = None
    """(sysid, compid) of the arm, from its HEARTBEAT (MAV_TYPE_GRIPPER, no autopilot)."""
    arm_state: str = "UNKNOWN"
    magnet: str = "UNKNOWN"
    joints_rad: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    end_effector_m: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    controller: tuple[int, int] | None = None
    last_refusal: str = "NONE"
    last_reason: str = ""
    """The latest warning text from the arm (a refusal's or failure's reason)."""
    answers: dict[int, Answer] = field(default_factory=dict)
    texts: deque[str] = field(default_factory=lambda: deque(maxlen=20))
    status_source: str = "none"
    """Where the state came from: ``PAYLOAD_ARM_STATUS`` (direct) or ``mirror`` (standard)."""
    last_heartbeat_s: float | None = None
    last_status_s: float | None = None
    heartbeats: int = 0
    seq_gaps: int = 0
    """Packets from the arm missing by its sequence numbers (the link's losses)."""
    _last_seq: int | None = None
    _chunks: dict[int, list[str]] = field(default_factory=dict)

    def link_ok(self, now: float) -> bool:
        """An arm HEARTBEAT was heard in the last :data:`LINK_LOST_S`."""
        return self.last_heartbeat_s is not None and now - self.last_heartbeat_s < LINK_LOST_S

    def absorb(self, now: float, msg: Any) -> str | None:
        """Take one message; a line worth showing (a command's answer, a text), or None."""
        kind = msg.get_type()
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        arm_heartbeat = kind == "HEARTBEAT" and msg.type == MAV_TYPE_GRIPPER
        if arm_heartbeat and msg.autopilot == MAV_AUTOPILOT_INVALID:
            self.target = source
            self.last_heartbeat_s = now
            self.heartbeats += 1
        if self.target is None or source != self.target:
            return None
        self._count_sequence(msg)
        if kind == "PAYLOAD_ARM_STATUS":
            self.last_status_s = now
            self.status_source = kind
            self.arm_state = _name(ARM_STATES, msg.arm_state)
            self.magnet = _name(MAGNET_STATES, msg.magnet_state)
            j, e = msg.joints, msg.end_effector
            self.joints_rad = (float(j[0]), float(j[1]), float(j[2]))
            self.end_effector_m = (float(e[0]), float(e[1]), float(e[2]))
            self.last_refusal = _name(REFUSALS, msg.last_refusal)
            held = (msg.controller_sysid, msg.controller_compid)
            self.controller = held if held != (0, 0) else None
        elif kind == "NAMED_VALUE_INT":
            self._mirror(now, msg.name, msg.value)
        elif kind == "DEBUG_VECT" and msg.name in ("PC_EE", "PC_JOINTS"):
            xyz = (float(msg.x), float(msg.y), float(msg.z))
            if msg.name == "PC_EE":
                self.end_effector_m = xyz
            else:
                self.joints_rad = xyz
        elif kind == "COMMAND_ACK":
            answer = Answer(msg.result, msg.progress, msg.result_param2, now)
            self.answers[msg.command] = answer
            name = COMMAND_NAMES.get(msg.command, str(msg.command))
            return None if not answer.final else f"{name}: {answer}"
        elif kind == "STATUSTEXT":
            return self._text(msg)
        return None

    def _count_sequence(self, msg: Any) -> None:
        seq = msg.get_seq()
        if self._last_seq is not None:
            self.seq_gaps += (seq - self._last_seq - 1) % 256
        self._last_seq = seq

    def _mirror(self, now: float, name: str, value: int) -> None:
        if name == "PC_STATE":
            if self.status_source != "PAYLOAD_ARM_STATUS":
                self.status_source = "mirror"
            self.last_status_s = now
            self.arm_state = _name(ARM_STATES, value & 0xFF)
            self.magnet = _name(MAGNET_STATES, value >> 8 & 0xFF)
            self.last_refusal = _name(REFUSALS, value >> 16 & 0xFF)
        elif name == "PC_CTRL":
            self.controller = (value >> 8 & 0xFF, value & 0xFF) if value else None

    def _text(self, msg: Any) -> str | None:
        """A whole STATUSTEXT (chunks joined: one id, chunk_seq 0.., a short last chunk)."""
        text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
        text_id = getattr(msg, "id", 0)
        if text_id:
            parts = self._chunks.setdefault(text_id, [])
            if getattr(msg, "chunk_seq", 0) == 0:
                parts.clear()
            parts.append(text)
            if len(text) == 50:
                return None
            text = "".join(self._chunks.pop(text_id))
        self.texts.append(text)
        if msg.severity <= 4:  # WARNING and worse: refusals and failures
            self.last_reason = text
        return text

    def status_line(self, now: float) -> str:
        """One line: arm, magnet, controller, link."""
        held = "-" if self.controller is None else f"{self.controller[0]}/{self.controller[1]}"
        link = "ok" if self.link_ok(now) else "LOST"
        return (
            f"arm {self.arm_state} magnet {self.magnet} control {held} "
            f"link {link} lost {self.seq_gaps}"
        )


def command_args(action: str, *args: str) -> tuple[int, tuple[float, ...]]:
    """(MAV_CMD, params) of a user action; ValueError with the usage when wrong.

    Actions: ``move X Y Z [body|level|ned]``, ``hold X Y Z [frame]``, ``park``, ``stop``,
    ``control take|release|takeover``, ``grab``, ``release``.
    """
    if action in ("move", "hold"):
        if len(args) not in (3, 4):
            raise ValueError(f"usage: {action} X Y Z [body|level|ned] (metres)")
        x, y, z = (float(a) for a in args[:3])
        frame = FRAMES.get(args[3] if len(args) == 4 else "body")
        if frame is None:
            raise ValueError(f"frame must be one of {', '.join(FRAMES)}")
        return (MOVE if action == "move" else HOLD), (float(frame), 0.0, 0.0, 0.0, x, y, z)
    if action in ("park", "stop") and not args:
        return (PARK if action == "park" else STOP), ()
    if action == "control" and len(args) == 1 and args[0] in ("take", "release", "takeover"):
        return CONTROL, {"take": (1.0,), "release": (2.0,), "takeover": (1.0, 1.0)}[args[0]]
    if action in ("grab", "release") and not args:
        return MAV_CMD_DO_GRIPPER, (0.0, 1.0 if action == "grab" else 0.0)
    raise ValueError(
        "usage: move|hold X Y Z [frame], park, stop, control take|release|takeover, grab, release"
    )


def padded(params: tuple[float, ...]) -> tuple[float, float, float, float, float, float, float]:
    """Seven COMMAND_LONG params (unset ones 0)."""
    p = (*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[:7]
    return (p[0], p[1], p[2], p[3], p[4], p[5], p[6])
