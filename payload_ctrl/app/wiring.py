"""From the configuration file's settings to the objects the process is built of."""

from __future__ import annotations

from dataclasses import replace

from payload_ctrl.board.protocol import ArmCommand, encode
from payload_ctrl.config import Config
from payload_ctrl.core.settings import ControllerSettings

COMMAND_FRAME_BYTES = len(encode(ArmCommand(0, (512, 512, 512), (0, 0, 0))))
"""Bytes of one ARM_COMMAND frame on the wire (framing included): what the scheduler paces."""


AT_ONCE_SECTIONS = ("arm", "region", "mount", "control", "filter")
"""Sections a running process takes at once when a parameter changes; the links' sections
(``[mavlink]``, ``[board]``, ``[log]``) are built at start and act at the next start."""


def acts_at_once(key: str) -> bool:
    """Whether a change of the setting at dotted ``key`` acts in the running process."""
    return key.split(".", 1)[0].split("[", 1)[0] in AT_ONCE_SECTIONS


def running_config(start: Config, changed: Config) -> Config:
    """What a process started with ``start`` runs on once ``changed`` is set: the sections that
    act at once from ``changed``, the links' sections still from ``start``."""
    return replace(changed, mavlink=start.mavlink, board=start.board, log=start.log)


def controller_settings(config: Config) -> ControllerSettings:
    """The controller core's settings for ``config`` (SI units)."""
    control = config.control
    return ControllerSettings(
        arm=config.to_arm_model(),
        region=config.to_work_region(),
        mount=config.to_mount(),
        attitude_stale_s=control.attitude_stale_s,
        tilt_limit_rad=control.tilt_limit_rad,
        hold_rate_hz=control.hold_rate_hz,
        move_tolerance_rad=control.move_tolerance_rad,
        phi_tie_rad=control.phi_tie_rad,
        board_timeout_s=config.board.status_timeout_s,
        baud=config.board.baud,
        allow_firmware_without_info=config.board.allow_firmware_without_info,
        command_frame_bytes=COMMAND_FRAME_BYTES,
        attitude_filter=config.filter.to_filter_config(),
    )
