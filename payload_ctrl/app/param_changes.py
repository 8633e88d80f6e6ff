"""What a parameter change means to the running process: whether it may be made now, and the
line that logs it."""

from __future__ import annotations

import logging
from pathlib import Path

from payload_ctrl.app.wiring import (
    acts_at_once,
    component_config,
    controller_settings,
    running_config,
)
from payload_ctrl.config import Config, config_items
from payload_ctrl.core.controller import Controller
from payload_ctrl.errors import PayloadCtrlError

log = logging.getLogger("payload_ctrl")


def change_refusal(core: Controller, start_config: Config, old: Config, new: Config) -> str:
    """Why a valid parameter change may not be made now ("" : it may).

    A change whose settings the core or the MAVLink component would refuse (now or at the
    next start) is refused, so a saved file always starts. The arm (geometry, limits,
    calibration, park pose), the work region and the mount change only while the arm is at
    rest with nothing running, so a change never moves a joint and no goal on its way was
    computed with the old numbers. ``start_config`` is the configuration the process started
    with (its links' settings are the running ones).
    """
    try:  # what this process and the next start build of it must build
        controller_settings(new)
        controller_settings(running_config(start_config, new))
        component_config(new)
    except PayloadCtrlError as err:
        return str(err)
    if (old.arm, old.region, old.mount) == (new.arm, new.region, new.mount):
        return ""
    why = core.calibration_refusal()
    return f"not at rest: {why}" if why else ""


def log_change(old: Config, new: Config, path: Path | None) -> None:
    """Log each setting changed (old -> new), those that act only at the next start marked,
    and where the change was saved (``path``; None: nowhere)."""
    was = config_items(old)
    changes = ", ".join(
        f"{key} {was[key]!r} -> {value!r}"
        + ("" if acts_at_once(key) else " (acts at the next start)")
        for key, value in config_items(new).items()
        if was.get(key) != value
    )
    if path is not None:
        log.info("parameter change %s; saved to %s", changes, path)
    else:
        log.info("parameter change %s; not saved (no --config file): lasts until exit", changes)
