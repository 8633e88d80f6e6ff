"""Preflight: is this vehicle ready for the arm? Read-only checks of the configuration, the board,
the MAVLink link, the recording directory and the signing key.

What is judged is pure (``judge_*`` take what was observed and return ``Finding`` s); what is
observed is gathered by ``observe_board`` and ``observe_mavlink``, which only listen, apart from
one board PING and one INFO_REQUEST (the board answers with a STATUS and an INFO and changes
nothing), the HEARTBEAT every MAVLink component sends so that routers learn its route, and, once
a ground station is heard, a TIMESYNC a second (its answer proves it receives us). Nothing
moves, the magnet is not touched, no stream rate is requested and nothing is written.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

from payload_ctrl.board.convert import identity_event, info_unknown
from payload_ctrl.board.link import BoardLink, open_failure_hint
from payload_ctrl.board.protocol import (
    NO_POSITION,
    NO_SERVO_ID,
    InfoReport,
    MagnetReport,
    RefusalReport,
    StatusFlags,
    StatusReport,
)
from payload_ctrl.config import Config
from payload_ctrl.core.identity import AX12A_MODEL, firmware_text, identity_fault, model_fits
from payload_ctrl.errors import PayloadCtrlError
from payload_ctrl.mavlink.signing import KeyFileError, signing_from_key_file

ATTITUDE_MIN_HZ = 20.0
"""ATTITUDE below this rate (Hz) is a warning: the controller asks for 50 Hz."""
VOLTAGE_RANGE_V = (9.0, 12.6)
"""AX-12A supply: 9-12 V (11.1 V recommended; ROBOTIS e-Manual); a full 3S pack reads 12.6 V."""
TEMPERATURE_WARN_C = 60
TEMPERATURE_FAIL_C = 70
"""An AX-12A shuts down at its temperature limit, 70 C by default (e-Manual)."""
DYNAMIXEL_ERRORS = {
    0x01: "input voltage",
    0x02: "angle limit",
    0x04: "overheating",
    0x08: "range",
    0x10: "checksum",
    0x20: "overload",
    0x40: "instruction",
}
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
MAV_MODE_FLAG_SAFETY_ARMED = 128
AUTOPILOT_NAMES = {0: "generic", 3: "ArduPilot", 12: "PX4"}
MAV_TYPE_NAMES = {1: "fixed wing", 2: "quadrotor", 13: "hexarotor", 14: "octorotor", 6: "GCS"}


class Verdict(Enum):
    """A check's outcome; SKIP: not applicable here (affects nothing)."""

    PASS = "pass"
    WARN = "warn"
    FAIL = "fail"
    SKIP = "skip"


@dataclass(frozen=True, slots=True)
class Finding:
    """One line of the preflight table: what was checked, the verdict, what was seen, what to do."""

    check: str
    verdict: Verdict
    detail: str
    todo: str = ""


def exit_status(findings: list[Finding]) -> int:
    """0 every check passed (or was skipped), 1 a warning, 2 a failure."""
    verdicts = {f.verdict for f in findings}
    return 2 if Verdict.FAIL in verdicts else 1 if Verdict.WARN in verdicts else 0


# ---------------------------------------------------------------- the board


@dataclass(frozen=True, slots=True)
class BoardObservation:
    """What the board link gave: an open error, or the first STATUS after a PING (or None), and
    the INFO that answers the link's INFO_REQUEST (None: none came; ``info_refused``: an older
    firmware refused it)."""

    url: str
    open_error: BaseException | None
    status: StatusReport | None
    waited_s: float
    info: InfoReport | None = None
    info_refused: bool = False
    listened_s: float = 0.0
    """How long the check listened for the STATUS and the INFO (s)."""


def observe_board(
    url: str, baud: int, timeout_s: float = 1.0, clock: Callable[[], float] = time.monotonic
) -> BoardObservation:
    """Open the board's port, PING it and wait up to ``timeout_s`` for a STATUS, then for the
    INFO the link asks for once the board answers (or an older firmware's refusal of it)."""
    errors: list[BaseException] = []

    def factory(*args: object, **kwargs: object) -> object:
        import serial

        try:
            return serial.serial_for_url(*args, **kwargs)
        except (OSError, serial.SerialException, ValueError) as exc:
            errors.append(exc)
            raise

    link = BoardLink(url, baud=baud, backoff_s=timeout_s * 2, serial_factory=factory)
    start = clock()
    status: StatusReport | None = None
    waited = timeout_s
    try:
        if not link.open(start):
            return BoardObservation(url, errors[-1] if errors else None, None, 0.0)
        while (now := clock()) - start < timeout_s:
            for report in link.poll(now):
                if isinstance(report, StatusReport) and status is None:
                    status, waited = report, now - start
                elif isinstance(report, InfoReport):
                    return BoardObservation(url, None, status, waited, info=report)
                elif isinstance(report, RefusalReport) and info_unknown(report):
                    return BoardObservation(url, None, status, waited, info_refused=True)
            time.sleep(0.01)
        return BoardObservation(url, None, status, waited, listened_s=timeout_s)
    finally:
        link.close()


def controllers_holding(device: str, proc: Path = Path("/proc")) -> list[tuple[int, str]]:
    """Other ``payload-ctrl run`` processes with ``device`` open: (pid, command line) each.

    Read from ``/proc/PID/fd`` (Linux; empty elsewhere or for a URL that is not a file). A
    second opener of a serial port takes bytes from the first: a check or a calibration beside a
    running controller would make it lose STATUS frames.
    """
    try:
        target = os.path.realpath(device, strict=True)
    except OSError:
        return []
    found = []
    me = os.getpid()
    for entry in proc.glob("[0-9]*"):
        pid = int(entry.name)
        if pid == me:
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
            words = [a.decode(errors="replace") for a in argv if a]
            if "run" not in words or not any("payload" in w for w in words):
                continue
            holds = any(os.path.realpath(fd) == target for fd in (entry / "fd").iterdir())
        except OSError:
            continue  # gone, or not ours to look at
        if holds:
            found.append((pid, " ".join(words)))
    return found


def judge_board(observation: BoardObservation, config: Config) -> list[Finding]:
    """The board's findings: link, firmware, each servo, supply, magnet."""
    o = observation
    if o.open_error is not None:
        return [
            Finding(
                "board link",
                Verdict.FAIL,
                f"{o.url}: cannot open ({o.open_error})",
                open_failure_hint(o.open_error),
            )
        ]
    s = o.status
    if s is None:
        return [
            Finding(
                "board link",
                Verdict.FAIL,
                f"{o.url} opened, no STATUS within {o.waited_s:.1f} s of a PING",
                f"check the board's power, the baud ({config.board.baud}), TX/RX crossed, and"
                " that the port is the board's",
            )
        ]
    findings = [
        Finding(
            "board link",
            Verdict.PASS,
            f"{o.url}: STATUS {o.waited_s * 1000:.0f} ms after PING; boot {s.boot_count},"
            f" {s.rx_errors} rx errors",
        ),
        _judge_firmware(o, config),
    ]
    if s.flags & StatusFlags.BROWNOUT_RESET:
        findings.append(
            Finding(
                "board supply",
                Verdict.WARN,
                "the last reset was a brown-out",
                "check the 12 V supply and its wiring under load (3 servos: up to 4.5 A)",
            )
        )
    joints = config.arm.joints
    for k, (servo, joint) in enumerate(zip(s.servos, joints, strict=True), 1):
        found = _judge_servo(
            k, servo.position_ticks, servo.error, servo.temperature_c, joint.servo_id
        )
        silent = servo.position_ticks == NO_POSITION
        findings.append(_with_identity(found, k, joint.servo_id, silent, o.info))
    findings.append(_judge_voltage(s.voltage_dv))
    findings.append(_judge_magnet(s.magnet))
    if s.flags & StatusFlags.PARKING:
        findings.append(
            Finding("board park", Verdict.WARN, "the boot park is running", "wait for it to end")
        )
    return findings


def _judge_firmware(o: BoardObservation, config: Config) -> Finding:
    """The firmware's version and build, and the servo ids it drives against the
    configuration's."""
    if o.info is None:
        why = (
            "the firmware refused INFO: older than 1.1.0"
            if o.info_refused
            else f"no INFO within {o.listened_s:.1f} s"
        )
        return Finding(
            "board firmware",
            Verdict.SKIP,
            f"not reported ({why})",
            "flash a firmware of 1.1.0 or later (make firmware) to have the version, the servo"
            " models and the wrong-id scan checked",
        )
    identity = identity_event(o.info)
    j = config.arm.joints
    wanted = (j[0].servo_id, j[1].servo_id, j[2].servo_id)
    ids = identity.servo_ids
    if ids != wanted:
        return Finding(
            "board firmware",
            Verdict.FAIL,
            f"{firmware_text(identity)}; {identity_fault(identity, wanted)}",
            "flash a firmware built for the configuration's ids, or fix arm.jN.servo_id",
        )
    return Finding(
        "board firmware",
        Verdict.PASS,
        f"{firmware_text(identity)}; drives servo ids {ids[0]}, {ids[1]}, {ids[2]}",
    )


def _with_identity(
    found: Finding, k: int, servo_id: int, silent: bool, info: InfoReport | None
) -> Finding:
    """A servo's finding with what INFO says of it: its model, or (``silent``: it does not
    answer the board's poll) the id a servo answers at."""
    if info is None:
        if found.verdict is Verdict.PASS:
            return Finding(found.check, found.verdict, f"{found.detail}; model not reported")
        return found
    servo = info.servos[k - 1]
    if silent:
        if info.stray_id == NO_SERVO_ID:
            return found
        return Finding(
            found.check,
            Verdict.FAIL,
            f"wrong servo id: no servo answers id {servo_id}, one answers id {info.stray_id}"
            " (the board's bus scan)",
            f"set that servo's id to {servo_id} (control table ID, address 3) with only it on"
            " the bus (Dynamixel Wizard, dynamixel_sdk), or check which joint it is",
        )
    if not model_fits(servo.model):
        return Finding(
            found.check,
            Verdict.FAIL,
            f"model {servo.model}, not an AX-12A ({AX12A_MODEL}); {found.detail}",
            "fit an AX-12A: the arm's speeds, torques and the board's supply are sized for it",
        )
    if found.verdict is Verdict.PASS:
        model = f"AX-12A (model {servo.model}, firmware {servo.firmware})"
        return Finding(found.check, found.verdict, f"{found.detail}; {model}")
    return found


def _judge_servo(k: int, ticks: int, error: int, temperature_c: int, servo_id: int) -> Finding:
    name = f"servo {k} (id {servo_id})"
    if ticks == NO_POSITION:
        return Finding(
            name,
            Verdict.FAIL,
            "does not answer the board's poll",
            f"check the servo bus daisy chain and that the servo's id is {servo_id} (a new"
            " AX-12A is id 1: set it with only that servo connected)",
        )
    bits = [text for bit, text in DYNAMIXEL_ERRORS.items() if error & bit]
    where = f"tick {ticks}, {temperature_c} C"
    if bits:
        return Finding(
            name,
            Verdict.FAIL,
            f"{where}; error: {', '.join(bits)}",
            "unload the arm, let it cool, check the supply; power-cycle to clear",
        )
    if temperature_c >= TEMPERATURE_FAIL_C:
        return Finding(name, Verdict.FAIL, where, "let it cool before flying")
    if temperature_c >= TEMPERATURE_WARN_C:
        return Finding(name, Verdict.WARN, where, "hot: unload the arm and let it cool")
    return Finding(name, Verdict.PASS, where)


def _judge_voltage(voltage_dv: int) -> Finding:
    lo, hi = VOLTAGE_RANGE_V
    volts = voltage_dv / 10.0
    if voltage_dv == 0:
        return Finding("servo supply", Verdict.FAIL, "no servo reports a voltage", "check 12 V")
    if not lo <= volts <= hi:
        return Finding(
            "servo supply",
            Verdict.FAIL if volts < lo else Verdict.WARN,
            f"{volts:.1f} V (lowest servo)",
            f"the AX-12A wants {lo:.0f}-{hi:.1f} V: check the step-down and the battery",
        )
    return Finding("servo supply", Verdict.PASS, f"{volts:.1f} V (lowest servo)")


def _judge_magnet(magnet: MagnetReport) -> Finding:
    if magnet in (MagnetReport.OFF, MagnetReport.ON):
        return Finding("magnet", Verdict.PASS, f"{magnet.name} (as the board last drove it)")
    if magnet is MagnetReport.UNKNOWN:
        return Finding(
            "magnet",
            Verdict.WARN,
            "UNKNOWN: the board lost track (a reset during a change)",
            "on the bench with nothing held, release once (MAV_CMD_DO_GRIPPER release)",
        )
    return Finding("magnet", Verdict.WARN, f"{magnet.name}: a change is under way", "check again")


# ---------------------------------------------------------------- MAVLink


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
        from pymavlink.dialects.v20 import common as mavlink2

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
        self._mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=compid)
        self._mav.robust_parsing = True
        # GRIPPER, no autopilot: as payload-ctrl run announces itself
        self._heartbeat = self._mav.heartbeat_encode(48, MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def poll(self) -> bool:
        """Take what has arrived (never blocks); whether anything had."""
        transport = self._transport
        if transport is None:
            return False
        now = self._clock()
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0
            # udpin before the first packet has nobody to send to yet
            with contextlib.suppress(OSError):
                transport.send(self._heartbeat.pack(self._mav))
        if len(self.seen.autopilots) == 1:
            self._mav.srcSystem = next(iter(self.seen.autopilots))
        if now >= self._next_timesync and self.seen.ground_stations:
            self._next_timesync = now + 1.0
            nonce = time.time_ns() | 1  # never 0: tc1 = 0 marks a request
            self.seen.timesyncs_sent.add(nonce)
            with contextlib.suppress(OSError):
                transport.send(self._mav.timesync_encode(0, nonce).pack(self._mav))
        self.seen.listened_s = now - self._start
        data = transport.recv()
        if not data:
            return False
        for msg in self._mav.parse_buffer(data) or []:
            _note(self.seen, msg)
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
                Verdict.FAIL,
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
                Verdict.FAIL,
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
                Verdict.FAIL,
                f"several autopilots heard: sysids {sorted(autopilots)}",
                "set mavlink.sysid to the vehicle's",
            )
        )
    for ap_sysid, (kind, autopilot, mode) in sorted(autopilots.items()):
        armed = bool(mode & MAV_MODE_FLAG_SAFETY_ARMED)
        findings.append(
            Finding(
                "autopilot",
                Verdict.WARN if armed else Verdict.PASS,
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
                    Verdict.FAIL,
                    f"no ATTITUDE from sysid {ap_sysid} in {seen.listened_s:.1f} s",
                    "stream it: ArduPilot SRn_EXTRA1 = 50; PX4 MAV_n_MODE onboard / MAV_n_RATE"
                    " (payload-ctrl run also asks for 50 Hz)",
                )
            )
        elif rate < ATTITUDE_MIN_HZ:
            findings.append(
                Finding(
                    "attitude",
                    Verdict.WARN,
                    f"{rate:.1f} Hz (the controller wants 50 Hz)",
                    "raise SRn_EXTRA1 (ArduPilot) or MAV_n_RATE (PX4); run asks for 50 Hz itself",
                )
            )
        else:
            findings.append(Finding("attitude", Verdict.PASS, f"{rate:.1f} Hz"))
    findings.append(_judge_ground_station(seen))
    return findings


def _judge_ground_station(seen: MavlinkObservation) -> Finding:
    """Whether a ground station is heard, and whether it proved it receives the arm's messages
    (it answered one of our TIMESYNC requests)."""
    if seen.answered:
        return Finding(
            "ground station",
            Verdict.PASS,
            f"GCS sysid {sorted(seen.answered)} answered the arm's TIMESYNC: it receives the"
            " arm's messages",
        )
    if seen.ground_stations:
        return Finding(
            "ground station",
            Verdict.SKIP,
            f"GCS sysid {sorted(seen.ground_stations)} heard on this link; reception of the"
            " arm's messages not proven: it answered no TIMESYNC",
            "MAVProxy answers TIMESYNC with `module load system_time` and `set target_system`"
            " the vehicle's (it ignores MAVLink PING); else look for the arm (component"
            " heartbeat type 48) in the GCS",
        )
    return Finding(
        "ground station",
        Verdict.SKIP,
        "none heard on this link (not needed on the bench)",
        "to see the arm in a GCS, route it (mavlink-router, docs/deploy/)",
    )


# ---------------------------------------------------------------- files


def judge_files(config: Config) -> list[Finding]:
    """The recording directory writable (probed), the signing key usable."""
    from payload_ctrl.tools.args import check_output_stem

    findings = []
    stem = config.log.tlog_path
    if not stem:
        findings.append(Finding("recording", Verdict.SKIP, "log.tlog_path is empty: no recording"))
    else:
        try:
            check_output_stem(stem)
            where = Path(stem).parent.resolve()
            findings.append(Finding("recording", Verdict.PASS, f"{where} is writable"))
        except PayloadCtrlError as exc:
            findings.append(
                Finding(
                    "recording",
                    Verdict.FAIL,
                    str(exc),
                    "make the directory and give the service user write access"
                    " (systemd: LogsDirectory=, docs/deploy/)",
                )
            )
    key = config.mavlink.signing_key_file
    if not key:
        findings.append(
            Finding(
                "signing key",
                Verdict.SKIP if not config.mavlink.signing_required else Verdict.FAIL,
                "mavlink.signing_key_file is empty: no signing",
            )
        )
    else:
        findings.append(judge_signing_key(Path(key), config.mavlink.signing_required))
    return findings


def judge_signing_key(key: Path, required: bool) -> Finding:
    """The key, and the timestamp and streams files beside it, read as ``run`` reads them (it
    refuses what fails here); a warning when others can read the key or its directory cannot
    be written (the timestamp is not saved then)."""
    warnings: list[tuple[str, str]] = []

    def warn(reason: str, fix: str) -> None:
        warnings.append((reason, fix))

    try:
        signing_from_key_file(key, required=required, unix_time_s=time.time(), warn=warn)
    except KeyFileError as exc:
        return Finding("signing key", Verdict.FAIL, exc.reason, exc.fix)
    except PayloadCtrlError as exc:
        return Finding("signing key", Verdict.FAIL, str(exc), "fix mavlink.signing_key_file")
    if not os.access(key.resolve().parent, os.W_OK):
        warnings.append(
            (
                f"{key}: its directory is not writable (timestamp file)",
                "let the service user write the key's directory",
            )
        )
    if warnings:
        reasons, fixes = zip(*warnings, strict=True)
        return Finding("signing key", Verdict.WARN, "; ".join(reasons), "; ".join(fixes))
    return Finding("signing key", Verdict.PASS, f"{key} is a valid key, mode and owner safe")
