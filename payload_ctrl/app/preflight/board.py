"""Preflight of the board: observed (one PING, one INFO_REQUEST: the board answers with a STATUS
and an INFO and changes nothing), then judged (link, firmware, each servo, supply, magnet).
Temperatures in C, voltages in V (the STATUS's decivolts), times in s."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from payload_ctrl.app.preflight.findings import CheckVerdict, Finding
from payload_ctrl.board.convert import identity_event, info_unknown
from payload_ctrl.board.link import BoardLink, open_failure_hint
from payload_ctrl.board.protocol import (
    NO_POSITION,
    NO_SERVO_ID,
    WHOLE_POLL_FIRMWARE,
    MagnetReport,
    StatusBits,
)
from payload_ctrl.board.reports import InfoReport, RefusalReport, StatusReport
from payload_ctrl.config import Config
from payload_ctrl.core.identity import AX12A_MODEL, firmware_text, identity_fault, model_fits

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

    link = BoardLink(  # one probe: its times outlast it, so nothing reopens the port within it
        url,
        baud=baud,
        status_timeout_s=timeout_s,
        backoff_s=timeout_s * 2,
        backoff_max_s=timeout_s * 2,
        serial_factory=factory,
    )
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


@dataclass(frozen=True, slots=True)
class RunningController:
    """A ``payload-ctrl run`` process holding the board's port: its pid and command line."""

    pid: int
    argv: tuple[str, ...]

    @property
    def command(self) -> str:
        return " ".join(self.argv)

    def flag(self, name: str) -> str | None:
        """The value its command line gives ``name`` (``--name VALUE`` or ``--name=VALUE``)."""
        for k, word in enumerate(self.argv):
            if word == name and k + 1 < len(self.argv):
                return self.argv[k + 1]
            if word.startswith(name + "="):
                return word.partition("=")[2]
        return None


def controllers_holding(device: str, proc: Path = Path("/proc")) -> list[RunningController]:
    """Other ``payload-ctrl run`` processes with ``device`` open.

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
            words = tuple(a.decode(errors="replace") for a in argv if a)
            if "run" not in words or not any("payload" in w for w in words):
                continue
            holds = any(os.path.realpath(fd) == target for fd in (entry / "fd").iterdir())
        except OSError:
            continue  # gone, or not ours to look at
        if holds:
            found.append(RunningController(pid, words))
    return found


def judge_board(observation: BoardObservation, config: Config) -> list[Finding]:
    """The board's findings: link, firmware, each servo, supply, magnet."""
    o = observation
    if o.open_error is not None:
        return [
            Finding(
                "board link",
                CheckVerdict.FAIL,
                f"{o.url}: cannot open ({o.open_error})",
                open_failure_hint(o.open_error),
            )
        ]
    s = o.status
    if s is None:
        return [
            Finding(
                "board link",
                CheckVerdict.FAIL,
                f"{o.url} opened, no STATUS within {o.waited_s:.1f} s of a PING",
                f"check the board's power, the baud ({config.board.baud}), TX/RX crossed, and"
                " that the port is the board's",
            )
        ]
    findings = [
        Finding(
            "board link",
            CheckVerdict.PASS,
            f"{o.url}: STATUS {o.waited_s * 1000:.0f} ms after PING; boot {s.boot_count},"
            f" {s.rx_errors} rx errors",
        ),
        _judge_firmware(o, config),
    ]
    if s.flags & StatusBits.BROWNOUT_RESET:
        findings.append(
            Finding(
                "board supply",
                CheckVerdict.WARN,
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
    findings.append(judge_magnet(s.magnet))
    if s.flags & StatusBits.PARKING:
        findings.append(
            Finding(
                "board park", CheckVerdict.WARN, "the boot park is running", "wait for it to end"
            )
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
            CheckVerdict.SKIP,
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
            CheckVerdict.FAIL,
            f"{firmware_text(identity)}; {identity_fault(identity, wanted)}",
            "flash a firmware built for the configuration's ids, or fix arm.jN.servo_id",
        )
    said = f"{firmware_text(identity)}; drives servo ids {ids[0]}, {ids[1]}, {ids[2]}"
    if identity.firmware is not None and identity.firmware < WHOLE_POLL_FIRMWARE:
        first = ".".join(map(str, WHOLE_POLL_FIRMWARE))
        return Finding(
            "board firmware",
            CheckVerdict.WARN,
            f"{said}; before {first} a STATUS may show a poll not read whole (joints read"
            " further apart than the way check allows for)",
            f"flash firmware {first} or later (make firmware)",
        )
    return Finding("board firmware", CheckVerdict.PASS, said)


def _with_identity(
    found: Finding, k: int, servo_id: int, silent: bool, info: InfoReport | None
) -> Finding:
    """A servo's finding with what INFO says of it: its model, or (``silent``: it does not
    answer the board's poll) the id a servo answers at."""
    if info is None:
        if found.verdict is CheckVerdict.PASS:
            return Finding(found.check, found.verdict, f"{found.detail}; model not reported")
        return found
    servo = info.servos[k - 1]
    if silent:
        if info.stray_id == NO_SERVO_ID:
            return found
        return Finding(
            found.check,
            CheckVerdict.FAIL,
            f"wrong servo id: no servo answers id {servo_id}, one answers id {info.stray_id}"
            " (the board's bus scan)",
            f"set that servo's id to {servo_id} (control table ID, address 3) with only it on"
            " the bus (Dynamixel Wizard, dynamixel_sdk), or check which joint it is",
        )
    if not model_fits(servo.model):
        return Finding(
            found.check,
            CheckVerdict.FAIL,
            f"model {servo.model}, not an AX-12A ({AX12A_MODEL}); {found.detail}",
            "fit an AX-12A: the arm's speeds, torques and the board's supply are sized for it",
        )
    if found.verdict is CheckVerdict.PASS:
        model = f"AX-12A (model {servo.model}, firmware {servo.firmware})"
        return Finding(found.check, found.verdict, f"{found.detail}; {model}")
    return found


def _judge_servo(k: int, ticks: int, error: int, temperature_c: int, servo_id: int) -> Finding:
    name = f"servo {k} (id {servo_id})"
    if ticks == NO_POSITION:
        return Finding(
            name,
            CheckVerdict.FAIL,
            "does not answer the board's poll",
            f"check the servo bus daisy chain and that the servo's id is {servo_id} (a new"
            " AX-12A is id 1: set it with only that servo connected)",
        )
    bits = [text for bit, text in DYNAMIXEL_ERRORS.items() if error & bit]
    where = f"tick {ticks}, {temperature_c} C"
    if bits:
        return Finding(
            name,
            CheckVerdict.FAIL,
            f"{where}; error: {', '.join(bits)}",
            "unload the arm, let it cool, check the supply; power-cycle to clear",
        )
    if temperature_c >= TEMPERATURE_FAIL_C:
        return Finding(name, CheckVerdict.FAIL, where, "let it cool before flying")
    if temperature_c >= TEMPERATURE_WARN_C:
        return Finding(name, CheckVerdict.WARN, where, "hot: unload the arm and let it cool")
    return Finding(name, CheckVerdict.PASS, where)


def _judge_voltage(voltage_dv: int) -> Finding:
    lo, hi = VOLTAGE_RANGE_V
    volts = voltage_dv / 10.0
    if voltage_dv == 0:
        return Finding(
            "servo supply", CheckVerdict.FAIL, "no servo reports a voltage", "check 12 V"
        )
    if not lo <= volts <= hi:
        return Finding(
            "servo supply",
            CheckVerdict.FAIL if volts < lo else CheckVerdict.WARN,
            f"{volts:.1f} V (lowest servo)",
            f"the AX-12A wants {lo:.0f}-{hi:.1f} V: check the step-down and the battery",
        )
    return Finding("servo supply", CheckVerdict.PASS, f"{volts:.1f} V (lowest servo)")


def judge_magnet(magnet: MagnetReport) -> Finding:
    """The magnet's finding from the board's belief (the running controller reports the same)."""
    if magnet in (MagnetReport.OFF, MagnetReport.ON):
        return Finding("magnet", CheckVerdict.PASS, f"{magnet.name} (as the board last drove it)")
    if magnet is MagnetReport.UNKNOWN:
        return Finding(
            "magnet",
            CheckVerdict.WARN,
            "UNKNOWN: the board lost track (a reset during a change)",
            "on the bench with nothing held, release once (MAV_CMD_DO_GRIPPER release)",
        )
    return Finding(
        "magnet", CheckVerdict.WARN, f"{magnet.name}: a change is under way", "check again"
    )
