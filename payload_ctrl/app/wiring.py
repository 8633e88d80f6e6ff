"""From the configuration file's settings to the objects the process is built of.

Every setting a library object takes from the configuration is passed here, in one place: the
controller core's settings, the MAVLink component's, the board link and MAVLink signing. The rest
are read at start where they are used: the links' URLs and the recording's path
(``tools/run.py``), the log level and format (``tools/run.py``), the recording's flush interval
(``app/process.py``).
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import serial

from payload_ctrl import __version__
from payload_ctrl.board.framing import encode
from payload_ctrl.board.link import BoardLink, SerialFactory
from payload_ctrl.board.protocol import ArmCommand
from payload_ctrl.config import Config, default_config
from payload_ctrl.config.keys import config_value, setting_rule
from payload_ctrl.config.params import param_defs
from payload_ctrl.core.settings import ControllerSettings
from payload_ctrl.estimation.target_track import TargetTrackConfig
from payload_ctrl.mavlink.component_config import ComponentConfig
from payload_ctrl.mavlink.events import events_json
from payload_ctrl.mavlink.ids import MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32
from payload_ctrl.mavlink.metadata import (
    ComponentIdentity,
    ComponentMetadata,
    ParamMeta,
    component_metadata,
    parameter_json,
)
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
        grab_waits_for_target=control.grab_waits_for_target,
        board_timeout_s=config.board.status_timeout_s,
        baud=config.board.baud,
        allow_firmware_without_info=config.board.allow_firmware_without_info,
        command_frame_bytes=COMMAND_FRAME_BYTES,
        attitude_filter=config.filter.to_filter_config(),
        target_track=TargetTrackConfig(position_std_m=control.target_noise_m),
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
        metadata=metadata_of(m.compid),
    )


_UNIT_IN_DOC = re.compile(r"\((m|deg|s|Hz|rpm|bit/s|deg/s|deg/s\^2|sigma)\)")
"""A unit as the settings' docs give it: ``(m)``, ``(deg/s)`` ..."""
_UNIT_OF_SUFFIX = (("_m", "m"), ("_deg", "deg"), ("_s", "s"), ("_hz", "Hz"), ("_rpm", "rpm"))
"""The key-name suffixes of units (docs/configuration.md: "Units are in the key names")."""
_GROUPS = {
    "arm": "Arm",
    "region": "Work region",
    "mount": "Mount",
    "mavlink": "MAVLink",
    "board": "Board link",
    "control": "Control",
    "filter": "Attitude filter",
    "log": "Recording",
}


def setting_units(key: str, doc: str) -> str:
    """The unit of the setting at dotted ``key`` (documented ``doc``): the one its doc names,
    else the one its name ends with; "" for none."""
    named = _UNIT_IN_DOC.search(doc)
    if named:
        return named.group(1)
    leaf = re.sub(r"\[\d+\]", "", key.rsplit(".", 1)[-1])
    return next((unit for suffix, unit in _UNIT_OF_SUFFIX if leaf.endswith(suffix)), "")


def parameter_docs() -> tuple[ParamMeta, ...]:
    """Every parameter's documentation for a ground station, from the one parameter table
    (``param_defs``: name, type, range, doc) and the settings' rules: integers travel as INT32
    (step 1), the rest as REAL32; enumerated ones list their values; the default is the
    embedded one; a setting that acts only at the next start is ``rebootRequired``."""
    defaults = default_config()
    docs = []
    for d in param_defs():
        _, rule = setting_rule(d.key)
        integer = d.param_type != MAV_PARAM_TYPE_REAL32
        section = d.key.split(".", 1)[0]
        joint = re.match(r"arm\.j(\d)\.|arm\.park_deg\[(\d)\]", d.key)
        group = _GROUPS[section]
        if joint:
            group = f"Arm joint {joint.group(1) or int(joint.group(2)) + 1}"
        choices = [c for c in (rule.choices if rule else ()) if not isinstance(c, str)]
        default = config_value(defaults, d.key)
        assert isinstance(default, int | float)
        docs.append(
            ParamMeta(
                name=d.name,
                param_type=MAV_PARAM_TYPE_INT32 if integer else MAV_PARAM_TYPE_REAL32,
                short_desc=d.doc.split(";", 1)[0],
                long_desc=f"{d.doc}. Setting {d.key}"
                + ("; acts at the next start." if not acts_at_once(d.key) else "; acts at once."),
                units=setting_units(d.key, d.doc),
                default=float(default),
                min_value=d.min_value,
                max_value=d.max_value,
                group=group,
                reboot_required=not acts_at_once(d.key),
                increment=1.0 if integer else None,
                values=tuple((float(c), str(c)) for c in choices),
            )
        )
    return tuple(docs)


COMPONENT_IDENTITY = ComponentIdentity(
    "payload-ctrl", "3-joint arm, AX-12A servos, OpenGrab EPM v3", __version__
)
"""What the general metadata says the component is."""


def metadata_of(compid: int) -> ComponentMetadata:
    """The component metadata component ``compid`` serves: parameters and events."""
    return component_metadata(
        COMPONENT_IDENTITY, compid, parameter_json(parameter_docs()), events_json()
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
