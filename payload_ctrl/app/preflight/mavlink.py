"""Preflight of the MAVLink link: listened to (our HEARTBEAT at 1 Hz so routers learn the route,
and a TIMESYNC a second once a ground station is heard: its answer proves it receives us), then
judged (the link, the autopilot, its attitude stream, a ground station). Rates in Hz, times in
s."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from payload_ctrl.app.preflight.findings import CheckVerdict, Finding
from payload_ctrl.config import Config
from payload_ctrl.errors import PayloadCtrlError

ATTITUDE_MIN_HZ = 20.0
"""ATTITUDE below this rate (Hz) is a warning: the controller asks for 50 Hz."""
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
MAV_MODE_FLAG_SAFETY_ARMED = 128
AUTOPILOT_NAMES = {0: "generic", 3: "ArduPilot", 12: "PX4"}
MAV_TYPE_NAMES = {1: "fixed wing", 2: "quadrotor", 13: "hexarotor", 14: "octorotor", 6: "GCS"}


@dataclass(slots=True)
class MavlinkObservation:
    """What a listening MAVLink link heard in ``listened_s``."""

    url: str
    open_error: str = ""
    listened_s: float = 0.0
    autopilots: dict[int, tuple[int, int, int]] = field(default_factory=dict)
    """sysid -> (MAV_TYPE, MAV_AUTOPILOT, base_mode) of its HEARTBEAT (component 1)."""
    attitudes: dict[int, int] = field(default_factory=dict)
    """sysid -> ATTITUDE messages heard from its autopilot."""
    ground_stations: set[int] = field(default_factory=set)
    """sysids of GCS heartbeats."""
    timesyncs_sent: set[int] = field(default_factory=set)
    """``ts1`` of the TIMESYNC requests sent to a heard ground station (ns)."""
    answered: set[int] = field(default_factory=set)
    """sysids of ground stations that answered one of them: they receive our messages."""


class MavlinkListener:
    """A MAVLink link that listens (it sends our HEARTBEAT at 1 Hz, so routers learn the
    route), noting what it hears in ``seen``. ``open`` errors go to ``seen.open_error``.

    Once a ground station's HEARTBEAT is heard it also sends, once a second, a TIMESYNC request
    (``tc1`` = 0, ``ts1`` = a nonce; MAVLink's time-sync protocol): a TIMESYNC from that ground
    station echoing the ``ts1`` proves it received one of our messages. It sends as the vehicle's
    system (the one autopilot heard, else 1), as ``payload-ctrl run`` does. MAVProxy answers it
    with its ``system_time`` module loaded and its ``target_system`` the vehicle's; MAVLink's PING
    (4) it ignores.
    """

    def __init__(self, url: str, compid: int, clock: Callable[[], float] = time.monotonic):
        from payload_ctrl.mavlink.transport import MavlinkTransport

        self.seen = MavlinkObservation(url)
        self._clock = clock
        self._start = clock()
        self._next_heartbeat = self._start
        self._next_timesync = self._start
        self._transport: MavlinkTransport | None = None
        try:
            self._transport = MavlinkTransport(url)
        except PayloadCtrlError as exc:
            self.seen.open_error = str(exc)
        self._mav, self._heartbeat = self._identity(compid)
        self._mav.robust_parsing = True

    def _identity(self, compid: int) -> tuple[Any, Any]:
        """The encoder we send with, and our HEARTBEAT: GRIPPER, no autopilot, as
        ``payload-ctrl run`` announces itself (the common dialect is all it decodes)."""
        from pymavlink.dialects.v20 import common as mavlink2

        mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=compid)
        return mav, mav.heartbeat_encode(48, MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def _follows_autopilot(self) -> bool:
        """Whether we send as the one autopilot heard's system (as the arm does)."""
        return True

    def _heard(self, msg: Any) -> None:
        """Note one message."""
        _note(self.seen, msg)

    def _send(self, message: Any) -> None:
        """Send ``message`` (an encoded MAVLink message); a send that fails is left."""
        if self._transport is not None:
            # udpin before the first packet has nobody to send to yet
            with contextlib.suppress(OSError):
                self._transport.send(message.pack(self._mav))

    def poll(self) -> bool:
        """Take what has arrived (never blocks); whether anything had."""
        transport = self._transport
        if transport is None:
            return False
        now = self._clock()
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0
            self._send(self._heartbeat)
        if len(self.seen.autopilots) == 1 and self._follows_autopilot():
            self._mav.srcSystem = next(iter(self.seen.autopilots))
        if now >= self._next_timesync and self.seen.ground_stations:
            self._next_timesync = now + 1.0
            nonce = time.time_ns() | 1  # never 0: tc1 = 0 marks a request
            self.seen.timesyncs_sent.add(nonce)
            self._send(self._mav.timesync_encode(0, nonce))
        self.seen.listened_s = now - self._start
        data = transport.recv()
        if not data:
            return False
        for msg in self._mav.parse_buffer(data) or []:
            self._heard(msg)
        return True

    def listen(self, seconds: float) -> MavlinkObservation:
        """Poll for ``seconds``; what has been heard so far."""
        end = self._clock() + seconds
        while self._transport is not None and self._clock() < end:
            if not self.poll():
                time.sleep(0.005)
        return self.seen

    def close(self) -> None:
        """Close the link."""
        if self._transport is not None:
            self._transport.close()
            self._transport = None


def observe_mavlink(
    url: str, listen_s: float, compid: int, clock: Callable[[], float] = time.monotonic
) -> MavlinkObservation:
    """Listen on ``url`` for ``listen_s`` seconds."""
    listener = MavlinkListener(url, compid, clock)
    try:
        return listener.listen(listen_s)
    finally:
        listener.close()


def _note(seen: MavlinkObservation, msg: object) -> None:
    get = getattr
    sysid, compid, name = msg.get_srcSystem(), msg.get_srcComponent(), msg.get_type()  # type: ignore[attr-defined]
    if name == "HEARTBEAT":
        kind, autopilot = get(msg, "type"), get(msg, "autopilot")
        if kind == MAV_TYPE_GCS:
            seen.ground_stations.add(sysid)
        elif compid == 1 and autopilot != MAV_AUTOPILOT_INVALID:
            seen.autopilots[sysid] = (kind, autopilot, get(msg, "base_mode"))
    elif name == "ATTITUDE" and compid == 1:
        seen.attitudes[sysid] = seen.attitudes.get(sysid, 0) + 1
    elif (
        name == "TIMESYNC"
        and sysid in seen.ground_stations
        and get(msg, "tc1") != 0
        and get(msg, "ts1") in seen.timesyncs_sent
    ):
        seen.answered.add(sysid)


def vehicle_armed(seen: MavlinkObservation) -> bool | None:
    """Whether a heard autopilot says it is armed; None when no autopilot was heard."""
    if not seen.autopilots:
        return None
    return any(mode & MAV_MODE_FLAG_SAFETY_ARMED for _, _, mode in seen.autopilots.values())


def judge_mavlink(seen: MavlinkObservation, config: Config) -> list[Finding]:
    """The MAVLink findings: the link, the autopilot, its attitude stream, a ground station."""
    if seen.open_error:
        return [
            Finding(
                "MAVLink link",
                CheckVerdict.FAIL,
                seen.open_error,
                "check mavlink.url (--mavlink): the port free, the device present",
            )
        ]
    sysid = config.mavlink.sysid
    autopilots = {k: v for k, v in seen.autopilots.items() if sysid in (0, k)}
    if not autopilots:
        return [
            Finding(
                "autopilot",
                CheckVerdict.FAIL,
                f"no autopilot HEARTBEAT in {seen.listened_s:.1f} s on {seen.url}",
                "check the wiring and mavlink.url; ArduPilot: SERIALn_PROTOCOL = 2 and"
                " SERIALn_BAUD; PX4: MAV_n_CONFIG (docs/deploy/)",
            ),
            _judge_ground_station(seen),
        ]
    findings = []
    if len(autopilots) > 1 and sysid == 0:
        findings.append(
            Finding(
                "autopilot",
                CheckVerdict.FAIL,
                f"several autopilots heard: sysids {sorted(autopilots)}",
                "set mavlink.sysid to the vehicle's",
            )
        )
    for ap_sysid, (kind, autopilot, mode) in sorted(autopilots.items()):
        armed = bool(mode & MAV_MODE_FLAG_SAFETY_ARMED)
        findings.append(
            Finding(
                "autopilot",
                CheckVerdict.WARN if armed else CheckVerdict.PASS,
                f"sysid {ap_sysid}, {AUTOPILOT_NAMES.get(autopilot, f'autopilot {autopilot}')},"
                f" {MAV_TYPE_NAMES.get(kind, f'type {kind}')}, {'ARMED' if armed else 'disarmed'}",
                "disarm for bench work" if armed else "",
            )
        )
        rate = seen.attitudes.get(ap_sysid, 0) / max(seen.listened_s, 1e-9)
        if rate == 0.0:
            findings.append(
                Finding(
                    "attitude",
                    CheckVerdict.FAIL,
                    f"no ATTITUDE from sysid {ap_sysid} in {seen.listened_s:.1f} s",
                    "stream it: ArduPilot SRn_EXTRA1 = 50; PX4 MAV_n_MODE onboard / MAV_n_RATE"
                    " (payload-ctrl run also asks for 50 Hz)",
                )
            )
        elif rate < ATTITUDE_MIN_HZ:
            findings.append(
                Finding(
                    "attitude",
                    CheckVerdict.WARN,
                    f"{rate:.1f} Hz (the controller wants 50 Hz)",
                    "raise SRn_EXTRA1 (ArduPilot) or MAV_n_RATE (PX4); run asks for 50 Hz itself",
                )
            )
        else:
            findings.append(Finding("attitude", CheckVerdict.PASS, f"{rate:.1f} Hz"))
    findings.append(_judge_ground_station(seen))
    return findings


def _judge_ground_station(seen: MavlinkObservation) -> Finding:
    """Whether a ground station is heard, and whether it proved it receives the arm's messages
    (it answered one of our TIMESYNC requests)."""
    if seen.answered:
        return Finding(
            "ground station",
            CheckVerdict.PASS,
            f"GCS sysid {sorted(seen.answered)} answered the arm's TIMESYNC: it receives the"
            " arm's messages",
        )
    if seen.ground_stations:
        return Finding(
            "ground station",
            CheckVerdict.SKIP,
            f"GCS sysid {sorted(seen.ground_stations)} heard on this link; reception of the"
            " arm's messages not proven: it answered no TIMESYNC",
            "MAVProxy answers TIMESYNC with `module load system_time` and `set target_system`"
            " the vehicle's (it ignores MAVLink PING); else look for the arm (component"
            " heartbeat type 48) in the GCS",
        )
    return Finding(
        "ground station",
        CheckVerdict.SKIP,
        "none heard on this link (not needed on the bench)",
        "to see the arm in a GCS, route it (mavlink-router, docs/deploy/)",
    )
