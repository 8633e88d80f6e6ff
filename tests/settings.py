"""The library's settings objects as the shipped configuration builds them, for tests.

Each builder goes through ``app/wiring.py`` (or, where the wiring has no builder, reads the same
key) from :func:`default_config`, so a test runs the numbers ``run`` uses; keyword arguments
override single settings (``dataclasses.replace`` for the dataclasses).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from payload_ctrl.app import wiring
from payload_ctrl.app.recording import Recorder
from payload_ctrl.board.link import BoardLink
from payload_ctrl.config import Config, default_config
from payload_ctrl.core.settings import ControllerSettings
from payload_ctrl.estimation.attitude import AttitudeFilterConfig
from payload_ctrl.estimation.target_track import TargetTrackConfig
from payload_ctrl.mavlink.component_config import ComponentConfig
from payload_ctrl.mavlink.signing import SigningConfig

SHIPPED: Config = default_config()
"""The embedded defaults: what ``run`` uses without a configuration file."""


def controller_settings(**overrides: Any) -> ControllerSettings:
    """The controller core's settings as shipped, with ``overrides``."""
    return replace(wiring.controller_settings(SHIPPED), **overrides)


def attitude_filter_config(**overrides: Any) -> AttitudeFilterConfig:
    """The attitude filter's tuning as shipped, with ``overrides``."""
    return replace(wiring.controller_settings(SHIPPED).attitude_filter, **overrides)


def target_track_config(**overrides: Any) -> TargetTrackConfig:
    """The target track's tuning as shipped, with ``overrides``."""
    return replace(wiring.controller_settings(SHIPPED).target_track, **overrides)


def component_config(**overrides: Any) -> ComponentConfig:
    """The MAVLink component's settings as shipped, with ``overrides``."""
    return replace(wiring.component_config(SHIPPED), **overrides)


def board_link(url: str, **overrides: Any) -> BoardLink:
    """A board link at ``url`` with the shipped settings, with ``overrides`` (``serial_factory``
    among them)."""
    shipped = wiring.board_link(SHIPPED, url)
    settings: dict[str, Any] = {
        "baud": shipped.baud,
        "status_timeout_s": shipped.status_timeout_s,
        "reopen_after_s": shipped.reopen_after_s,
        "backoff_s": shipped.backoff_s,
        "backoff_max_s": shipped.backoff_max_s,
    }
    return BoardLink(url, **(settings | overrides))


def signing_config(key: bytes, **overrides: Any) -> SigningConfig:
    """MAVLink 2 signing with ``key`` as shipped (``mavlink.signing_required``), with
    ``overrides``."""
    settings: dict[str, Any] = {"key": key, "required": SHIPPED.mavlink.signing_required}
    return SigningConfig(**(settings | overrides))


def recorder(stem: Path, **overrides: Any) -> Recorder:
    """A recording at ``stem`` flushed as shipped (``log.flush_interval_s``), with
    ``overrides`` (``clock`` among them)."""
    settings: dict[str, Any] = {"flush_interval_s": SHIPPED.log.flush_interval_s}
    return Recorder(stem, **(settings | overrides))
