"""The model's reports to the companion: STATUS (the flags the servos and the magnet add to the
board's own, the servos' last poll) and INFO (version, build, each servo's identity and caps)."""

from __future__ import annotations

from mcu_emulator.firmware.config import FIRMWARE_VERSION, FirmwareConfig
from mcu_emulator.firmware.servos import ServoState
from payload_ctrl.board.protocol import NO_POSITION, MagnetReport, StatusBits
from payload_ctrl.board.reports import InfoReport, ServoInfo, ServoReport, StatusReport


def status_report(
    servos: list[ServoState],
    flags: StatusBits,
    *,
    last_seq: int,
    boot_count: int,
    magnet: MagnetReport,
    rx_errors: int,
) -> StatusReport:
    """A STATUS of the board's ``flags`` with SERVO_TIMEOUT, SERVO_ERROR and SERVO_SHUTDOWN
    added as the servos' last poll says; the supply is the lowest voltage a servo read (dV)."""
    s = servos
    if any(not x.answered for x in s):
        flags |= StatusBits.SERVO_TIMEOUT
    if any(x.error for x in s if x.answered):
        flags |= StatusBits.SERVO_ERROR
    if any(x.shut_down for x in s if x.answered):
        flags |= StatusBits.SERVO_SHUTDOWN
    volts = [x.voltage_dv for x in s if x.answered]
    return StatusReport(
        last_seq=last_seq,
        boot_count=boot_count,
        flags=flags,
        magnet=magnet,
        moving=(
            s[0].answered and s[0].moving,
            s[1].answered and s[1].moving,
            s[2].answered and s[2].moving,
        ),
        voltage_dv=min(volts) if volts else 0,
        rx_errors=rx_errors & 0xFF,
        servos=(_servo_report(s[0]), _servo_report(s[1]), _servo_report(s[2])),
    )


def info_report(config: FirmwareConfig, servos: list[ServoState], stray_id: int) -> InfoReport:
    """INFO: the firmware's version and build, the id of a servo found with a wrong id, and each
    servo's model, firmware and the caps the board drives it with."""
    infos = tuple(
        ServoInfo(ident, s.model, s.firmware, s.torque_limit, s.speed_cap)
        for ident, s in zip(config.servo_ids, servos, strict=True)
    )
    return InfoReport(FIRMWARE_VERSION, config.build_id, stray_id, (infos[0], infos[1], infos[2]))


def _servo_report(s: ServoState) -> ServoReport:
    if not s.answered:
        return ServoReport(NO_POSITION, 0, 0, 0)
    return ServoReport(s.position, s.load, s.error, s.temperature_c)
