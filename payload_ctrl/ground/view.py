"""What a ground station knows of the arm, from the MAVLink messages it hears (sans-I/O).

:class:`ArmView` takes decoded pymavlink messages (anything with ``get_type()``,
``get_srcSystem()``, ``get_srcComponent()`` and the fields as attributes) with the time they
arrived, and keeps the arm's address, state, magnet, controller, attitude, the last answer to
each of our commands with its reason, the last refusal, long STATUSTEXTs joined from their chunks,
and the link's health. It reads the dialect's PAYLOAD_ARM_STATUS on direct links and the standard
mirror (NAMED_VALUE_INT ``PC_STATE`` / ``PC_CTRL``, DEBUG_VECT ``PC_EE`` / ``PC_ATT``) through an
autopilot.

It is bound to one arm: the address it is given, else the first gripper HEARTBEAT heard
(MAV_TYPE_GRIPPER, autopilot INVALID). The binding never changes by itself; other grippers are
counted (:attr:`ArmView.others`), said once each, and nothing of theirs is taken. A COMMAND_ACK
is ours when the bound arm sent it to our own address. :func:`command_args` builds the
COMMAND_LONG for each user action, so the MAVProxy module and the teleop UI send the same.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from payload_ctrl.kinematics.frames import body_to_level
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
from payload_ctrl.vectors import NAN3, Vec3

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
HEARTBEAT_PERIOD_S = 1.0
"""The arm's HEARTBEAT period (s; docs/operations.md "What it does at start")."""
HEARTBEAT_LATE_S = 0.75
"""A heartbeat later than its period by more than this (s) counts one lost (receive jitter of
a loaded link stays well below)."""


Address = tuple[int, int]
"""(sysid, compid) of a MAVLink component."""
Params = tuple[float, float, float, float, float, float, float]
"""The seven params of a COMMAND_LONG."""


def _name(names: tuple[str, ...], value: int) -> str:
    return names[value] if 0 <= value < len(names) else str(value)


def parse_address(text: str) -> Address:
    """``SYS/COMP`` (each 1-255) as (sysid, compid); ValueError saying why when it is not."""
    parts = text.split("/")
    try:
        sysid, compid = (int(p) for p in parts)
    except ValueError:
        raise ValueError(f"{text!r} is not SYS/COMP (two whole numbers, e.g. 1/50)") from None
    if not (1 <= sysid <= 255 and 1 <= compid <= 255):
        raise ValueError(f"{text!r}: system and component ids are 1-255")
    return sysid, compid


def address_text(address: Address | None) -> str:
    """``SYS/COMP``, or ``-`` for none."""
    return "-" if address is None else f"{address[0]}/{address[1]}"


@dataclass
class Answer:
    """A COMMAND_ACK for one of our commands: MAV_RESULT, progress, reason (PAYLOAD_REFUSAL)."""

    command: int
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


class Heard(NamedTuple):
    """What one message meant to the view."""

    line: str | None = None
    """Worth showing: a final answer, a text, another gripper heard for the first time."""
    answer: Answer | None = None
    """The bound arm's COMMAND_ACK to us (IN_PROGRESS ones too)."""


NOTHING = Heard()


@dataclass
class ArmView:
    """The arm as heard by a ground station (times in s, monotonic, passed in)."""

    target: Address | None = None
    """(sysid, compid) of the arm: as given, else from the first gripper HEARTBEAT heard."""
    own: Address | None = None
    """Our (sysid, compid): a COMMAND_ACK to anyone else is not ours (None: take every ACK)."""
    others: dict[Address, int] = field(default_factory=dict)
    """Other grippers heard (HEARTBEAT type GRIPPER, autopilot INVALID): heartbeats of each."""
    foreign_acks: int = 0
    """The bound arm's COMMAND_ACKs to other stations, left alone."""
    arm_state: str = "UNKNOWN"
    magnet: str = "UNKNOWN"
    joints_rad: Vec3 = NAN3
    end_effector_m: Vec3 = NAN3
    attitude_rad: tuple[float, float] = (math.nan, math.nan)
    """(roll, pitch) the arm turns the level frame with, as it reports it; NaN: it has none."""
    controller: Address | None = None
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
    """Packets from the arm missing by its sequence numbers: the link's losses on a direct link,
    but through an autopilot also every dialect message it drops by design (PAYLOAD_ARM_STATUS:
    docs/mavlink.md), so ``lost`` counts heartbeats there."""
    heartbeat_gaps: int = 0
    """The arm's HEARTBEATs missing by their arrival times (``HEARTBEAT_PERIOD_S`` apart)."""
    _last_seq: int | None = None
    _chunks: dict[int, list[str]] = field(default_factory=dict)

    def link_ok(self, now: float) -> bool:
        """An arm HEARTBEAT was heard in the last :data:`LINK_LOST_S`."""
        return self.last_heartbeat_s is not None and now - self.last_heartbeat_s < LINK_LOST_S

    def absorb(self, now: float, msg: Any) -> Heard:
        """Take one message: what it meant (:data:`NOTHING` for most)."""
        kind = msg.get_type()
        source = (msg.get_srcSystem(), msg.get_srcComponent())
        gripper = kind == "HEARTBEAT" and msg.type == MAV_TYPE_GRIPPER
        if gripper and msg.autopilot == MAV_AUTOPILOT_INVALID:
            if self.target is None:
                self.target = source  # the first heard, for good
            if source != self.target:
                return self._another(source)
            if self.last_heartbeat_s is not None:
                late = (now - self.last_heartbeat_s - HEARTBEAT_LATE_S) / HEARTBEAT_PERIOD_S
                self.heartbeat_gaps += max(0, math.floor(late))
            self.last_heartbeat_s = now
            self.heartbeats += 1
        if self.target is None or source != self.target:
            return NOTHING
        self._count_sequence(msg)
        if kind == "PAYLOAD_ARM_STATUS":
            self.last_status_s = now
            self.status_source = kind
            self.arm_state = _name(ARM_STATES, msg.arm_state)
            self.magnet = _name(MAGNET_STATES, msg.magnet_state)
            j, e = msg.joints, msg.end_effector
            self.joints_rad = (float(j[0]), float(j[1]), float(j[2]))
            self.end_effector_m = (float(e[0]), float(e[1]), float(e[2]))
            # a dialect module older than the attitude fields has none: unknown
            roll, pitch = getattr(msg, "roll", math.nan), getattr(msg, "pitch", math.nan)
            self.attitude_rad = (float(roll), float(pitch))
            self.last_refusal = _name(REFUSALS, msg.last_refusal)
            held = (msg.controller_sysid, msg.controller_compid)
            self.controller = held if held != (0, 0) else None
        elif kind == "NAMED_VALUE_INT":
            self._mirror(now, msg.name, msg.value)
        elif kind == "DEBUG_VECT" and msg.name in ("PC_EE", "PC_JOINTS", "PC_ATT"):
            xyz = (float(msg.x), float(msg.y), float(msg.z))
            if msg.name == "PC_EE":
                self.end_effector_m = xyz
            elif msg.name == "PC_ATT":
                self.attitude_rad = xyz[:2]
            else:
                self.joints_rad = xyz
        elif kind == "COMMAND_ACK":
            return self._ack(now, msg)
        elif kind == "STATUSTEXT":
            return Heard(self._text(msg))
        return NOTHING

    def _another(self, source: Address) -> Heard:
        """Another gripper's heartbeat: counted, said the first time."""
        first = source not in self.others
        self.others[source] = self.others.get(source, 0) + 1
        if not first:
            return NOTHING
        return Heard(
            f"WARNING: another gripper at {address_text(source)}, ignored: bound to "
            f"{address_text(self.target)} ({len(self.others)} other(s) heard)"
        )

    def _ack(self, now: float, msg: Any) -> Heard:
        """The arm's COMMAND_ACK: ours only when sent to our address."""
        to = (getattr(msg, "target_system", 0), getattr(msg, "target_component", 0))
        if self.own is not None and to != self.own:
            self.foreign_acks += 1
            return NOTHING
        answer = Answer(msg.command, msg.result, msg.progress, msg.result_param2, now)
        self.answers[msg.command] = answer
        name = COMMAND_NAMES.get(msg.command, str(msg.command))
        return Heard(f"{name}: {answer}" if answer.final else None, answer)

    @property
    def direct(self) -> bool:
        """Whether the arm's own status arrives: nothing on the way drops the dialect's messages,
        so every sequence gap is a loss."""
        return self.status_source == "PAYLOAD_ARM_STATUS"

    def lost_text(self) -> str:
        """The arm's packets the link lost: sequence gaps on a direct link; through an autopilot,
        which drops the dialect's messages by design, missing heartbeats."""
        if self.direct:
            return str(self.seq_gaps)
        return f"{self.heartbeat_gaps} heartbeats"

    def position_known(self) -> bool:
        """The arm has reported where its end effector is."""
        return all(math.isfinite(v) for v in self.end_effector_m)

    def level_end_effector(self) -> Vec3 | None:
        """The measured end effector in the level frame (m), turned with the attitude the arm
        reports (the arm base frame taken as the body frame, as with the default mount); None
        when either is unknown."""
        roll, pitch = self.attitude_rad
        if not (self.position_known() and math.isfinite(roll) and math.isfinite(pitch)):
            return None
        return body_to_level(self.end_effector_m, roll, pitch)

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
        """One line: arm, magnet, controller, link (and other grippers heard, if any)."""
        link = "ok" if self.link_ok(now) else "LOST"
        line = (
            f"arm {self.arm_state} magnet {self.magnet} control {address_text(self.controller)} "
            f"link {link} lost {self.lost_text()}"
        )
        return line + (f" OTHER GRIPPERS {len(self.others)}" if self.others else "")

    def others_text(self) -> str:
        """The other grippers heard, with their heartbeat counts ("" if none)."""
        return ", ".join(f"{address_text(a)} ({n})" for a, n in sorted(self.others.items()))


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


def padded(params: tuple[float, ...]) -> Params:
    """Seven COMMAND_LONG params (unset ones 0)."""
    p = (*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[:7]
    return (p[0], p[1], p[2], p[3], p[4], p[5], p[6])
