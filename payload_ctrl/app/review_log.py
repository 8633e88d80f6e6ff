"""What the recorded .tlog itself says, for the review page: who flew (the autopilot's HEARTBEAT
and AUTOPILOT_VERSION, the arm's ids), the messages for people (every STATUSTEXT), the mode and
mission timeline (the autopilot's HEARTBEAT custom_mode, MISSION_CURRENT), each command with
its answer (``commands.CommandLedger``) and the arm's own counters (PAYLOAD_ARM_STATUS).

``FlightLog.take`` is fed decoded messages (sans-I/O, tested with made ones); ``read_flight_log``
reads a .tlog into one, decoding only the messages it keeps (a flight's 100 Hz ATTITUDE is most
of the file and is skipped on its id).
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink import mavutil

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.recording import read_tlog
from payload_ctrl.app.review_commands import CommandLedger, enum_name
from payload_ctrl.mavlink.ids import MSG_ID_AUTOPILOT_VERSION

MAV_AUTOPILOT_INVALID = 8
MAV_MODE_FLAG_SAFETY_ARMED = 128
WANTED_IDS = frozenset(
    {
        0,  # HEARTBEAT
        42,  # MISSION_CURRENT
        46,  # MISSION_ITEM_REACHED
        75,  # COMMAND_INT
        76,  # COMMAND_LONG
        77,  # COMMAND_ACK
        MSG_ID_AUTOPILOT_VERSION,
        253,  # STATUSTEXT
        dialect.MAVLINK_MSG_ID_PAYLOAD_ARM_STATUS,
    }
)
"""The message ids the review reads from the .tlog."""
_SEVERITY = {v: k.removeprefix("MAV_SEVERITY_") for k, v in vars(dialect).items()
             if k.startswith("MAV_SEVERITY_") and isinstance(v, int)}  # fmt: skip
_RELEASE = {0: "dev", 64: "alpha", 128: "beta", 192: "rc", 255: "official"}
"""FIRMWARE_VERSION_TYPE: the low byte of AUTOPILOT_VERSION.flight_sw_version."""


def packet_msgid(packet: bytes) -> int | None:
    """The message id in a MAVLink 1 or 2 packet's header; None when it is neither."""
    if len(packet) >= 10 and packet[0] == 0xFD:
        return int(packet[7] | packet[8] << 8 | packet[9] << 16)
    if len(packet) >= 6 and packet[0] == 0xFE:
        return int(packet[5])
    return None


def firmware_text(sw_version: int, custom: Iterable[int]) -> str:
    """AUTOPILOT_VERSION.flight_sw_version as ``1.14.3 official`` (bytes: major, minor, patch,
    release type), with the custom version (a git hash, 8 bytes) when there is one."""
    major, minor, patch, kind = struct.pack(">I", sw_version & 0xFFFFFFFF)
    text = f"{major}.{minor}.{patch} {_RELEASE.get(kind, f'type {kind}')}"
    tag = bytes(custom).rstrip(b"\0")
    return f"{text} ({tag.hex()})" if tag else text


@dataclass(frozen=True, slots=True)
class Text:
    """A STATUSTEXT: time (s since the flight's start), sender ids, severity name, text."""

    time_s: float
    sender: tuple[int, int]
    severity: str
    text: str


@dataclass
class ArmCounter:
    """One of the arm's counters since its start, summed over its restarts (a counter that
    goes down is a new run of the arm counting from 0)."""

    before: int = 0
    latest: int | None = None
    series: list[tuple[float, int]] = field(default_factory=list)
    """(s since the flight's start, the count so far) at each change."""

    def take(self, t: float, value: int) -> None:
        if self.latest is not None and value < self.latest:
            self.before += self.latest
        if value != self.latest:
            self.series.append((t, self.before + value))
        self.latest = value

    @property
    def total(self) -> int | None:
        """The count over the whole log; None when the log has no status of the arm."""
        return None if self.latest is None else self.before + self.latest


@dataclass
class FlightLog:
    """The review's reading of a .tlog; times in s since ``start_unix_s``."""

    start_unix_s: float
    arm_ids: frozenset[tuple[int, int]]
    autopilot: dict[str, str] = field(default_factory=dict)
    texts: list[Text] = field(default_factory=list)
    modes: list[tuple[float, str, bool]] = field(default_factory=list)
    """(time, the autopilot's mode name, armed) at each change."""
    mission: list[tuple[float, int, int]] = field(default_factory=list)
    """(time, MISSION_CURRENT seq, its mission's item count) at each change."""
    reached: list[tuple[float, int]] = field(default_factory=list)
    commands: CommandLedger = field(init=False)
    arm_refusals: ArmCounter = field(default_factory=ArmCounter)
    arm_errors: ArmCounter = field(default_factory=ArmCounter)
    arm_link_drops: ArmCounter = field(default_factory=ArmCounter)
    last_refusal: dict[str, int] = field(default_factory=dict)
    """The arm's ``last_refusal`` name at each increase of its refusal count, counted."""
    _autopilot_ids: tuple[int, int] | None = None
    _text_of: tuple[tuple[int, int], int] = ((0, 0), 0)

    def __post_init__(self) -> None:
        self.commands = CommandLedger(self.arm_ids)

    def take(self, unix_s: float, msg: Any) -> None:
        """One decoded message recorded at ``unix_s``."""
        t = unix_s - self.start_unix_s
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self._heartbeat(t, sender, msg)
        elif kind == "STATUSTEXT":
            self._text(t, sender, msg)
        elif kind == "AUTOPILOT_VERSION" and sender not in self.arm_ids:
            self.autopilot["firmware"] = firmware_text(
                msg.flight_sw_version, msg.flight_custom_version
            )
            self.autopilot["board"] = f"board version {msg.board_version}, uid {msg.uid:#x}"
        elif kind == "MISSION_CURRENT" and sender == self._autopilot_ids:
            if not self.mission or self.mission[-1][1:] != (msg.seq, msg.total):
                self.mission.append((t, msg.seq, msg.total))
        elif kind == "MISSION_ITEM_REACHED" and sender == self._autopilot_ids:
            self.reached.append((t, msg.seq))
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            self.commands.command(t, sender, msg)
        elif kind == "COMMAND_ACK":
            self.commands.ack(t, sender, msg)
        elif kind == "PAYLOAD_ARM_STATUS" and sender in self.arm_ids:
            before = self.arm_refusals.total
            self.arm_refusals.take(t, msg.refusal_count)
            if before is not None and (self.arm_refusals.total or 0) > before:
                name = enum_name("PAYLOAD_REFUSAL", msg.last_refusal).removeprefix(
                    "PAYLOAD_REFUSAL_"
                )
                self.last_refusal[name] = self.last_refusal.get(name, 0) + 1
            self.arm_errors.take(t, msg.error_count)
            self.arm_link_drops.take(t, msg.link_drop_count)

    def _text(self, t: float, sender: tuple[int, int], msg: Any) -> None:
        """A STATUSTEXT, or the next chunk of one (MAVLink 2's ``id``, ``chunk_seq``: a text
        longer than 50 characters comes in several)."""
        chunk, text_id = getattr(msg, "chunk_seq", 0), getattr(msg, "id", 0)
        if text_id and chunk and (sender, text_id) == self._text_of:
            last = self.texts[-1]
            self.texts[-1] = Text(last.time_s, sender, last.severity, last.text + str(msg.text))
            return
        self._text_of = (sender, text_id)
        severity = _SEVERITY.get(msg.severity, str(msg.severity))
        self.texts.append(Text(t, sender, severity, str(msg.text)))

    def _heartbeat(self, t: float, sender: tuple[int, int], msg: Any) -> None:
        if msg.autopilot == MAV_AUTOPILOT_INVALID or sender in self.arm_ids:
            return
        if self._autopilot_ids is None:
            self._autopilot_ids = sender
            self.autopilot.update(
                ids=f"{sender[0]}/{sender[1]}",
                autopilot=enum_name("MAV_AUTOPILOT", msg.autopilot),
                vehicle=enum_name("MAV_TYPE", msg.type),
                mavlink="MAVLink 2" if msg.get_msgbuf()[:1] == b"\xfd" else "MAVLink 1",
            )
        if sender != self._autopilot_ids:
            return
        mode = mavutil.mode_string_v10(msg)
        armed = bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
        if not self.modes or self.modes[-1][1:] != (mode, armed):
            self.modes.append((t, mode, armed))


def read_flight_log(
    tlog: Path, start_unix_s: float, arm_ids: Iterable[tuple[int, int]]
) -> FlightLog:
    """The review's reading of ``tlog``, times counted from ``start_unix_s`` (Unix s); the
    packets of ``arm_ids`` are the arm's own."""
    log = FlightLog(start_unix_s, frozenset(arm_ids))
    mav = dialect.MAVLink(None)
    mav.robust_parsing = True
    for time_us, packet in read_tlog(tlog):
        if packet_msgid(packet) not in WANTED_IDS:
            continue
        for msg in mav.parse_buffer(packet) or []:
            if msg.get_type() != "BAD_DATA":
                log.take(time_us / 1e6, msg)
    log.commands.finish()
    return log
