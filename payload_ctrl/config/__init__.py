"""The configuration: every setting of payload-ctrl, its defaults, the TOML file and its checks.

A :class:`Config` is a tree of frozen dataclasses, one per section of the file (``[arm]``,
``[region]``, ``[mount]``, ``[mavlink]``, ``[board]``, ``[control]``, ``[filter]``, ``[log]``).
Units are in the key names (``min_deg``, ``a_m``, ``max_rpm``, ``status_hz``); the ``to_*``
builders and ``*_rad`` properties give SI.

- :mod:`~payload_ctrl.config.schema`: the sections and their defaults (the thesis's arm and region:
  docs/kinematics.md).
- :mod:`~payload_ctrl.config.rules`: what each setting accepts and the whole-config rules; a
  refusal raises :class:`payload_ctrl.errors.ConfigError` ``"<dotted.key>: <reason>"``, e.g.
  ``"arm.j2.max_deg: 200.0 is above the maximum 180"``; nothing is half-applied.
- :mod:`~payload_ctrl.config.load`: a TOML file or text over the defaults.
- :mod:`~payload_ctrl.config.keys`: one setting by its dotted key (``region.allowed[0].lo[2]``).
- :mod:`~payload_ctrl.config.dump`: the commented TOML dump.
- :mod:`~payload_ctrl.config.edit`: the user's file rewritten after a change, layout kept.
- :mod:`~payload_ctrl.config.params`: the MAVLink parameter table over the configuration.
"""

from payload_ctrl.config.dump import (
    DUMP_FIRST_LINE,
    DUMP_LAST_LINE,
    comment_lines,
    dump_toml,
    toml_value,
)
from payload_ctrl.config.keys import config_items, config_value, config_with, setting_rule
from payload_ctrl.config.load import (
    config_from_mapping,
    load_config,
    load_config_text,
    parse_toml,
)
from payload_ctrl.config.rules import Rule
from payload_ctrl.config.schema import (
    BAUD_RATES,
    MOUNT_LIMIT_M,
    REGION_LIMIT_M,
    ArmConfig,
    BoardConfig,
    BoxConfig,
    Config,
    ControlConfig,
    FilterConfig,
    JointConfig,
    LogConfig,
    MavlinkConfig,
    MountConfig,
    RegionConfig,
    default_config,
)

__all__ = [
    "BAUD_RATES",
    "DUMP_FIRST_LINE",
    "DUMP_LAST_LINE",
    "MOUNT_LIMIT_M",
    "REGION_LIMIT_M",
    "ArmConfig",
    "BoardConfig",
    "BoxConfig",
    "Config",
    "ControlConfig",
    "FilterConfig",
    "JointConfig",
    "LogConfig",
    "MavlinkConfig",
    "MountConfig",
    "RegionConfig",
    "Rule",
    "comment_lines",
    "config_from_mapping",
    "config_items",
    "config_value",
    "config_with",
    "default_config",
    "dump_toml",
    "load_config",
    "load_config_text",
    "parse_toml",
    "setting_rule",
    "toml_value",
]
