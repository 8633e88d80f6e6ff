"""Preflight beside a running controller: its state read over MAVLink, never from the board.

A controller that holds the board's port (the service started at boot) must keep it: a second
reader of a serial port takes bytes from the first. So ``check`` asks the running controller
instead, as a MAVLink client of the port the controller listens on (its ``udpin`` or ``tcpin``,
from its own command line or configuration): the client's HEARTBEAT makes it a known peer of the
controller's UDP server, which then sends it what it sends every peer (docs/mavlink.md,
"Connection strings"): the controller's HEARTBEAT and PAYLOAD_ARM_STATUS (10 Hz: board link and
age, servo errors, board fault, arm and magnet state, attitude and age, counters). A
MAV_CMD_REQUEST_MESSAGE for PAYLOAD_ARM_STATUS asks for one at once. Nothing else is sent; the
configured MAVLink port itself is not opened (a second listener on it would take the
controller's packets).

What MAVLink does not carry is said, not guessed: each servo's tick, temperature and error bits,
the supply voltage and the board's firmware and servo models are the board's STATUS and INFO,
which only the port's holder reads; PAYLOAD_ARM_STATUS carries their sum (SERVO_ERROR: an
overload, overheating or voltage alarm; BOARD_FAULT). Times in ms where the message has them.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from payload_ctrl.app.preflight.board import RunningController, judge_magnet
from payload_ctrl.app.preflight.findings import CheckVerdict, Finding
from payload_ctrl.app.preflight.mavlink import MAV_AUTOPILOT_INVALID, MavlinkListener
from payload_ctrl.board.protocol import MagnetReport
from payload_ctrl.config import Config, load_config
from payload_ctrl.core.events import ArmState
from payload_ctrl.errors import PayloadCtrlError
from payload_ctrl.mavlink.status import PayloadStatusFlags

MAV_TYPE_GRIPPER = 48
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_STATE_CRITICAL = 5
CHECK_SYSID = 255
CHECK_COMPID = 191
"""The check's own ids as a client (MAV_COMP_ID_ONBOARD_COMPUTER)."""
MSG_PAYLOAD_ARM_STATUS = 54101
MAV_CMD_REQUEST_MESSAGE = 512
AGE_UNKNOWN_MS = 65535
STOP_FIRST = "stop the service for the full board check (sudo systemctl stop payload-ctrl)"


def controller_url(running: RunningController, fallback: Config) -> str:
    """The MAVLink URL the running controller uses: its ``--mavlink``, else its ``--config``
    file's ``mavlink.url`` (``fallback``'s when that file cannot be read here)."""
    given = running.flag("--mavlink")
    if given:
        return given
    path = running.flag("--config")
    if path:
        with contextlib.suppress(PayloadCtrlError, OSError):
            return load_config(Path(path)).mavlink.url
    return fallback.mavlink.url


def client_url(listening: str) -> str | None:
    """The URL that reaches a controller listening at ``listening`` (``udpin`` / ``udp`` ->
    ``udpout``, ``tcpin`` -> ``tcp``; any address -> loopback); None when it does not listen
    (``udpout``, ``tcp``, serial: it is the one that connects)."""
    kind, _, rest = listening.partition(":")
    host, _, port = rest.rpartition(":")
    client = {"udpin": "udpout", "udp": "udpout", "tcpin": "tcp"}.get(kind)
    if client is None or not host or not port:
        return None
    if host in ("0.0.0.0", "", "::"):
        host = "127.0.0.1"
    return f"{client}:{host}:{port}"


@dataclass(frozen=True, slots=True)
class ArmStatusSeen:
    """The fields of the latest PAYLOAD_ARM_STATUS check judges."""

    arm_state: int
    magnet_state: int
    flags: PayloadStatusFlags
    board_age_ms: int
    attitude_age_ms: int
    error_count: int
    refusal_count: int


@dataclass(slots=True)
class ServiceObservation:
    """What the link to the running controller gave in ``listened_s``."""

    url: str
    open_error: str = ""
    listened_s: float = 0.0
    heartbeat: tuple[int, int, int] | None = None
    """(sysid, compid, system_status) of the controller's HEARTBEAT."""
    status: ArmStatusSeen | None = None
    statuses: int = 0
    """PAYLOAD_ARM_STATUS messages heard."""


class ServiceListener(MavlinkListener):
    """A MAVLink client of the running controller at ``url``, decoding the dialect: our
    HEARTBEAT (an onboard computer, ids CHECK_SYSID / CHECK_COMPID, never the arm's) once a
    second and one REQUEST_MESSAGE for PAYLOAD_ARM_STATUS once the controller (component
    ``compid``) is heard. The controller's HEARTBEAT and status go to ``service``; everything
    else heard to ``seen`` (the MAVLink checks' observation, for a router port)."""

    def __init__(self, url: str, compid: int, clock: Callable[[], float] = time.monotonic):
        self.service = ServiceObservation(url)
        self._compid = compid
        self._asked = False
        super().__init__(url, compid, clock)
        self.service.open_error = self.seen.open_error

    def _identity(self, compid: int) -> tuple[Any, Any]:
        from mavlink_defs.generated import payload_ctrl as dialect

        mav = dialect.MAVLink(None, srcSystem=CHECK_SYSID, srcComponent=CHECK_COMPID)
        beat = mav.heartbeat_encode(MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, 0)
        return mav, beat

    def _follows_autopilot(self) -> bool:
        return False

    def poll(self) -> bool:
        if self.service.heartbeat is not None and not self._asked:
            self._asked = True
            sysid, compid, _ = self.service.heartbeat
            self._send(
                self._mav.command_long_encode(
                    sysid,
                    compid,
                    MAV_CMD_REQUEST_MESSAGE,
                    0,
                    MSG_PAYLOAD_ARM_STATUS,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                )
            )
        busy = super().poll()
        self.service.listened_s = self.seen.listened_s
        return busy

    def _heard(self, msg: Any) -> None:
        get = getattr
        sysid, compid, name = msg.get_srcSystem(), msg.get_srcComponent(), msg.get_type()
        if compid != self._compid:
            super()._heard(msg)
        elif name == "HEARTBEAT" and get(msg, "type") == MAV_TYPE_GRIPPER:
            self.service.heartbeat = (sysid, compid, get(msg, "system_status"))
        elif name == "PAYLOAD_ARM_STATUS":
            self.service.statuses += 1
            self.service.status = ArmStatusSeen(
                get(msg, "arm_state"),
                get(msg, "magnet_state"),
                PayloadStatusFlags(get(msg, "flags")),
                get(msg, "board_age_ms"),
                get(msg, "attitude_age_ms"),
                get(msg, "error_count"),
                get(msg, "refusal_count"),
            )
        else:
            super()._heard(msg)


class Polled(Protocol):
    def poll(self) -> bool: ...


def listen_all(listeners: Sequence[Polled], seconds: float) -> None:
    """Poll every listener for ``seconds``."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        busy = False
        for listener in listeners:
            busy = listener.poll() or busy
        if not busy:
            time.sleep(0.005)


def judge_service(seen: ServiceObservation, running: RunningController) -> list[Finding]:
    """The board's and the controller's findings from the running controller's MAVLink."""
    who = f"PID {running.pid}"
    if seen.open_error:
        return [Finding("controller", CheckVerdict.FAIL, seen.open_error, "check mavlink.url")]
    if seen.heartbeat is None:
        return [
            Finding(
                "controller",
                CheckVerdict.FAIL,
                f"{who} holds the board but sent no HEARTBEAT in {seen.listened_s:.1f} s to"
                f" {seen.url}",
                "see its log (journalctl -u payload-ctrl); a controller that does not answer"
                f" cannot be checked: {STOP_FIRST}",
            )
        ]
    sysid, compid, state = seen.heartbeat
    findings = [
        Finding(
            "controller",
            CheckVerdict.FAIL if state == MAV_STATE_CRITICAL else CheckVerdict.PASS,
            f"{who} runs ({running.command}); heard as {sysid}/{compid} at {seen.url}",
            "a fault: see its log (journalctl -u payload-ctrl)"
            if state == MAV_STATE_CRITICAL
            else "",
        )
    ]
    s = seen.status
    if s is None:
        findings.append(
            Finding(
                "board link",
                CheckVerdict.FAIL,
                f"no PAYLOAD_ARM_STATUS from {sysid}/{compid} in {seen.listened_s:.1f} s",
                "its status stream may be stopped (MAV_CMD_SET_MESSAGE_INTERVAL -1): 0 restores it",
            )
        )
        return findings
    return findings + _judge_status(s)


def _judge_status(s: ArmStatusSeen) -> list[Finding]:
    flags = s.flags
    through = "as the running controller reads it"
    if flags & PayloadStatusFlags.BOARD_LINK_OK:
        link = Finding(
            "board link", CheckVerdict.PASS, f"STATUS {s.board_age_ms} ms old ({through})"
        )
    else:
        age = "none" if s.board_age_ms == AGE_UNKNOWN_MS else f"{s.board_age_ms} ms old"
        link = Finding(
            "board link",
            CheckVerdict.FAIL,
            f"the running controller has no recent board STATUS (latest: {age})",
            "check the board's power and its USB cable; see the controller's log",
        )
    rows = [link]
    if flags & PayloadStatusFlags.BOARD_FAULT:
        rows.append(
            Finding("board fault", CheckVerdict.FAIL, "the board reports a fault", STOP_FIRST)
        )
    if flags & PayloadStatusFlags.SERVO_ERROR:
        rows.append(
            Finding(
                "servos",
                CheckVerdict.FAIL,
                "a servo reports an error (overload, overheating or voltage)",
                f"unload the arm, let it cool, check the supply; {STOP_FIRST}",
            )
        )
    else:
        rows.append(Finding("servos", CheckVerdict.PASS, f"no servo error ({through})"))
    rows.append(
        Finding(
            "servo detail",
            CheckVerdict.SKIP,
            "each servo's tick, temperature and errors, the supply voltage and the board's"
            " firmware are read by the port's holder only (not on MAVLink)",
            STOP_FIRST,
        )
    )
    rows.append(_judge_arm(s.arm_state))
    rows.append(_judge_magnet(s.magnet_state, bool(flags & PayloadStatusFlags.GRAB_MISSED)))
    if flags & PayloadStatusFlags.ATTITUDE_OK:
        rows.append(
            Finding("attitude", CheckVerdict.PASS, f"{s.attitude_age_ms} ms old ({through})")
        )
    else:
        age = "none" if s.attitude_age_ms == AGE_UNKNOWN_MS else f"{s.attitude_age_ms} ms old"
        rows.append(
            Finding(
                "attitude",
                CheckVerdict.FAIL,
                f"the running controller has no fresh vehicle attitude (latest: {age})",
                "check the autopilot link and its ATTITUDE stream (ArduPilot SRn_EXTRA1, PX4"
                " MAV_n_RATE); the controller asks for 50 Hz",
            )
        )
    return rows


def _judge_arm(state: int) -> Finding:
    try:
        arm = ArmState(state)
    except ValueError:
        return Finding("arm", CheckVerdict.FAIL, f"unknown arm state {state}", "")
    if arm is ArmState.FAULT:
        return Finding("arm", CheckVerdict.FAIL, "FAULT", "see the controller's log")
    if arm in (ArmState.MOVING, ArmState.HOLDING):
        return Finding("arm", CheckVerdict.WARN, f"{arm.name}: a request runs", "check again")
    if arm is ArmState.BOOTING:
        return Finding("arm", CheckVerdict.WARN, "BOOTING: no board status yet", "check again")
    return Finding("arm", CheckVerdict.PASS, arm.name)


def _judge_magnet(state: int, missed: bool) -> Finding:
    try:
        magnet = MagnetReport(state)
    except ValueError:
        return Finding("magnet", CheckVerdict.FAIL, f"unknown magnet state {state}", "")
    if missed:
        return Finding(
            "magnet",
            CheckVerdict.WARN,
            f"{magnet.name}, a grab missed (on, holding nothing)",
            "release once (MAV_CMD_DO_GRIPPER release)",
        )
    return judge_magnet(magnet)
