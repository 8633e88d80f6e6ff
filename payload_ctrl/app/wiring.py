"""From the configuration file's settings to the objects the process is built of."""

from __future__ import annotations

from payload_ctrl.board.protocol import ArmCommand, encode
from payload_ctrl.config import Config
from payload_ctrl.core.settings import ControllerSettings

COMMAND_FRAME_BYTES = len(encode(ArmCommand(0, (512, 512, 512), (0, 0, 0))))
"""Bytes of one ARM_COMMAND frame on the wire (framing included): what the scheduler paces."""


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
        command_frame_bytes=COMMAND_FRAME_BYTES,
        attitude_filter=config.filter.to_filter_config(),
    )
