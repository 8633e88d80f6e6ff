"""From the configuration file's settings to the objects the process is built of.

Every setting a library object takes from the configuration is passed here, in one place: the
controller core's settings, the MAVLink component's, the board link and MAVLink signing. The rest
are read at start where they are used: the links' URLs and the recording's path
(``tools/run.py``), the log level and format (``tools/run.py``), the recording's flush interval
(``app/process.py``).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import serial

from payload_ctrl.board.framing import encode
from payload_ctrl.board.link import BoardLink, SerialFactory
from payload_ctrl.board.protocol import ArmCommand
from payload_ctrl.config import Config
from payload_ctrl.core.settings import ControllerSettings
from payload_ctrl.mavlink.component_config import ComponentConfig
from payload_ctrl.mavlink.signing import SigningConfig, Warn, signing_from_key_file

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


def component_config(config: Config) -> ComponentConfig:
    """The MAVLink component's settings for ``config``."""
    m = config.mavlink
    return ComponentConfig(
        sysid=m.sysid or 1,
        latch_sysid=m.sysid == 0,
        compid=m.compid,
        gripper_instance=m.gripper_instance or None,
        heartbeat_period_s=1.0 / m.heartbeat_hz,
        status_rate_hz=m.status_hz,
        statustext_rate_hz=m.statustext_max_hz,
        signing_required=m.signing_required,
        gripper_ack=m.gripper_ack,
        param_encoding=m.param_encoding,
    )


def board_link(
    config: Config, url: str, serial_factory: SerialFactory = serial.serial_for_url
) -> BoardLink:
    """The board's serial link at ``url``, its port opened by ``serial_factory`` (at the first
    poll)."""
    b = config.board
    return BoardLink(
        url,
        baud=b.baud,
        status_timeout_s=b.status_timeout_s,
        backoff_s=b.reconnect_min_s,
        backoff_max_s=b.reconnect_max_s,
        serial_factory=serial_factory,
    )


def signing_config(
    config: Config, unix_time_s: float, warn: Warn | None = None
) -> SigningConfig | None:
    """MAVLink 2 signing from the key file ``config`` names, None when it names none.

    ``unix_time_s`` is the wall clock now (s since 1970); ``warn`` is told when others can read
    the key (None: a log warning). Raises ConfigError when the key file cannot be used.
    """
    key = config.mavlink.signing_key_file
    if not key:
        return None
    return signing_from_key_file(
        Path(key), required=config.mavlink.signing_required, unix_time_s=unix_time_s, warn=warn
    )
