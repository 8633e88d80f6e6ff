"""The MAVLink parameter table over the configuration: names, types, ranges, checks, persistence.

A fixed, ordered set of ArduPilot-style names (at most 16 characters, the PARAM_VALUE ``param_id``
size), each mapped to one dotted configuration key. :class:`ParamTable` answers the PARAM protocol's
questions (``names``, ``get``, ``param_type``) and applies ``set``: the value becomes a new
:class:`~payload_ctrl.config.Config`, which is checked as a whole (a minimum above its maximum, a
work region that leaves out the parking pose, travel outside the servo range are refused); an
accepted value is written to the configuration file before it takes effect (only that value: the
user's comments and layout stay; the previous file is kept as ``.bak``; atomically), so a restart
reloads it; a refused one changes nothing and says why.

Only the first allowed box of the work region is a parameter (``REG_*``); more boxes and keep-out
boxes are set in the file. Strings (URLs, paths, log level) and the signing settings are file-only:
a link cannot switch off its own protection.

REAL32 values travel as float32. A set keeps the shortest decimal that reads back as the same
float32 (0.15 stays 0.15 in the file, not 0.15000000596), and a value whose float32 equals the
current value's float32 changes nothing (a ground station writing back what it read keeps the
file's exact value).
"""

from __future__ import annotations

import logging
import math
import os
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from payload_ctrl.config.edit import update_config_file
from payload_ctrl.config.keys import config_value, config_with, setting_rule
from payload_ctrl.config.schema import Config
from payload_ctrl.errors import ConfigError
from payload_ctrl.mavlink.ids import (
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    MAV_PARAM_TYPE_UINT8,
)

log = logging.getLogger("payload_ctrl")

PARAM_NAME_MAX = 16
"""PARAM_VALUE ``param_id`` is char[16]: a name of 16 characters has no terminating NUL."""

_INTEGER_RANGES = {MAV_PARAM_TYPE_UINT8: (0, 255), MAV_PARAM_TYPE_INT32: (-(2**31), 2**31 - 1)}

OnChange = Callable[[Config, Config], None]
"""Called as ``on_change(old, new)`` after an accepted change has been saved."""
ChangeGuard = Callable[[Config, Config], str]
"""Called as ``guard(old, new)`` before a valid change is saved: why not now ("" to go on)."""


@dataclass(frozen=True, slots=True)
class ParamDef:
    """One parameter: its name, MAV_PARAM_TYPE, accepted range and the setting it maps to.

    ``min_value`` and ``max_value`` are the setting's own bounds (for a ground station's editor);
    whether a value is accepted is decided on the whole configuration.
    """

    name: str
    key: str
    param_type: int
    min_value: float
    max_value: float
    doc: str


_REAL32, _INT32, _UINT8 = MAV_PARAM_TYPE_REAL32, MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_UINT8
_AXES = ("X", "Y", "Z")


def _joint_rows(n: int) -> tuple[tuple[str, str, int], ...]:
    """Joint ``n``'s parameters: geometry, travel, speed, calibration, parking angle.

    Only joint 1 has ``D_M``: joints 2 and 3 must have d = 0, so a parameter could only be 0.
    """
    j, key = f"ARM_J{n}", f"arm.j{n}"
    offset = ((f"{j}_D_M", f"{key}.d_m", _REAL32),) if n == 1 else ()
    return (
        (f"{j}_A_M", f"{key}.a_m", _REAL32),
        *offset,
        (f"{j}_MIN_DEG", f"{key}.min_deg", _REAL32),
        (f"{j}_MAX_DEG", f"{key}.max_deg", _REAL32),
        (f"{j}_MAX_RPM", f"{key}.max_rpm", _REAL32),
        (f"{j}_SERVO_ID", f"{key}.servo_id", _UINT8),
        (f"{j}_ZERO_TICK", f"{key}.zero_tick", _REAL32),
        (f"{j}_SIGN", f"{key}.sign", _INT32),
        (f"{j}_PARK_DEG", f"arm.park_deg[{n - 1}]", _REAL32),
    )


_TABLE: tuple[tuple[str, str, int], ...] = (
    *_joint_rows(1),
    *_joint_rows(2),
    *_joint_rows(3),
    *(
        (f"REG_{axis}_{end}", f"region.allowed[0].{corner}[{i}]", _REAL32)
        for i, axis in enumerate(_AXES)
        for end, corner in (("MIN", "lo"), ("MAX", "hi"))
    ),
    *((f"MNT_{axis}_M", f"mount.offset_m[{i}]", _REAL32) for i, axis in enumerate(_AXES)),
    ("MNT_ROLL_DEG", "mount.rpy_deg[0]", _REAL32),
    ("MNT_PITCH_DEG", "mount.rpy_deg[1]", _REAL32),
    ("MNT_YAW_DEG", "mount.rpy_deg[2]", _REAL32),
    ("MAV_SYSID", "mavlink.sysid", _UINT8),
    ("MAV_COMPID", "mavlink.compid", _UINT8),
    ("MAV_GRIP_INST", "mavlink.gripper_instance", _UINT8),
    ("HB_RATE_HZ", "mavlink.heartbeat_hz", _REAL32),
    ("STAT_RATE_HZ", "mavlink.status_hz", _REAL32),
    ("STXT_MAX_HZ", "mavlink.statustext_max_hz", _REAL32),
    ("BRD_BAUD", "board.baud", _INT32),
    ("BRD_TIMEOUT_S", "board.status_timeout_s", _REAL32),
    ("BRD_RECON_MIN_S", "board.reconnect_min_s", _REAL32),
    ("BRD_RECON_MAX_S", "board.reconnect_max_s", _REAL32),
    ("ATT_STALE_S", "control.attitude_stale_s", _REAL32),
    ("TILT_MAX_DEG", "control.tilt_limit_deg", _REAL32),
    ("HOLD_RATE_HZ", "control.hold_rate_hz", _REAL32),
    ("MOVE_TOL_DEG", "control.move_tolerance_deg", _REAL32),
    ("PHI_TIE_DEG", "control.phi_tie_deg", _REAL32),
    ("TGT_NOISE_M", "control.target_noise_m", _REAL32),
    ("FLT_ANG_NSE_DEG", "filter.angle_noise_deg", _REAL32),
    ("FLT_RATE_NSE", "filter.rate_noise_deg_s", _REAL32),
    ("FLT_ACC_NSE", "filter.accel_noise_deg_s2", _REAL32),
    ("FLT_GATE_SIGMA", "filter.gate_sigma", _REAL32),
    ("LOG_FLUSH_S", "log.flush_interval_s", _REAL32),
)
"""(name, dotted key, MAV_PARAM_TYPE) in the order PARAM_REQUEST_LIST sends them."""


def param_defs() -> tuple[ParamDef, ...]:
    """Every parameter, in table order, with its range and description from the configuration."""
    defs = []
    for name, key, ptype in _TABLE:
        _, rule = setting_rule(key)
        lo_int, hi_int = _INTEGER_RANGES.get(ptype, (-math.inf, math.inf))
        lo: float = lo_int
        hi: float = hi_int
        doc = ""
        if rule is not None:
            doc = rule.doc
            if rule.choices:
                numbers = [float(c) for c in rule.choices if not isinstance(c, str)]
                lo, hi = min(numbers), max(numbers)
            else:
                lo = rule.lo if rule.lo is not None else lo
                hi = rule.hi if rule.hi is not None else hi
        defs.append(ParamDef(name, key, ptype, float(lo), float(hi), doc))
    return tuple(defs)


def float32(value: float) -> float:
    """``value`` rounded to the nearest float32 (raises OverflowError beyond float32's range)."""
    result: float = struct.unpack("<f", struct.pack("<f", value))[0]
    return result


def shortest_float32_decimal(value: float) -> float:
    """The shortest decimal whose float32 is ``value``'s float32 (0.15000000596 -> 0.15)."""
    target = float32(value)
    for digits in range(1, 10):
        candidate = float(f"{target:.{digits}g}")
        try:
            if float32(candidate) == target:
                return candidate
        except OverflowError:
            continue  # rounded up past float32's largest value
    return target  # not reached: 9 significant digits identify every float32


def value_refusal(value: float, param_type: int) -> str:
    """Why ``value`` cannot be the value of a parameter of MAV_PARAM_TYPE ``param_type`` ("" if
    it can): not finite; for an integer type a fraction or beyond the type; beyond float32."""
    if not math.isfinite(value):
        return f"{value!r} is not a finite number"
    if param_type != MAV_PARAM_TYPE_REAL32:
        if not float(value).is_integer():
            return f"{value!r} is not an integer"
        lo, hi = _INTEGER_RANGES[param_type]
        if not lo <= value <= hi:
            return f"{int(value)} does not fit the parameter type ({lo}..{hi})"
        return ""
    try:
        float32(value)
    except OverflowError:
        return f"{value!r} does not fit a float32"
    return ""


class ParamTable:
    """The parameter table over a configuration, with whole-config checks and persistence.

    Parameters
    ----------
    config:
        The configuration in force at start (as loaded from ``path``).
    path:
        The configuration file: every accepted change rewrites the changed value in it,
        atomically, keeping the rest as written and the previous file as ``<path>.bak``
        (:func:`payload_ctrl.config.edit.update_config_file`). None keeps changes in memory
        only, until the process ends.
    on_change:
        Called as ``on_change(old, new)`` after each accepted change is saved, e.g. to rebuild
        the arm model. Not called for refused values or values that change nothing. An
        exception it raises reaches the caller of ``set``; the change stays in force.
    guard:
        Asked as ``guard(old, new)`` once a change is valid, before it is saved: a non-empty
        answer refuses it with that reason (e.g. a calibration change while the arm moves).
    """

    def __init__(
        self,
        config: Config,
        path: str | os.PathLike[str] | None = None,
        on_change: OnChange | None = None,
        guard: ChangeGuard | None = None,
    ) -> None:
        self._config = config
        self._path = Path(path) if path is not None else None
        self._on_change = on_change
        self._guard = guard
        self._defs = {d.name: d for d in param_defs()}
        self._names = tuple(self._defs)

    @property
    def config(self) -> Config:
        """The configuration in force."""
        return self._config

    @property
    def path(self) -> Path | None:
        """The file changes are saved to (None: not saved)."""
        return self._path

    def names(self) -> Sequence[str]:
        """Every parameter name in the fixed order; ``param_index`` is the position."""
        return self._names

    def index(self, name: str) -> int:
        """Position of ``name`` in :meth:`names`; raises KeyError if unknown."""
        self._definition(name)
        return self._names.index(name)

    def definition(self, name: str) -> ParamDef:
        """Type, range, key and description of ``name``; raises KeyError if unknown."""
        return self._definition(name)

    def get(self, name: str) -> float:
        """Current value of ``name``; raises KeyError if unknown."""
        return self._value(self._config, self._definition(name))

    def param_type(self, name: str) -> int:
        """MAV_PARAM_TYPE of ``name`` (1 UINT8, 6 INT32, 9 REAL32); raises KeyError if unknown."""
        return self._definition(name).param_type

    def set(self, name: str, value: float) -> tuple[bool, float, str]:
        """Set ``name`` to ``value`` if the whole resulting configuration is valid, and save it.

        Returns
        -------
        (accepted, value_in_force, reason)
            ``value_in_force`` is what :meth:`get` returns afterwards (the kept value when
            refused); ``reason`` says why a value was refused, naming the configuration key
            (empty when accepted).

        Raises
        ------
        KeyError
            ``name`` is not a parameter (nothing changes).
        """
        d = self._definition(name)
        old = self._config
        current = self._value(old, d)
        new_value, why = self._coerce(d, value, current)
        if why:
            return False, current, f"{name}: {why}"
        if new_value == config_value(old, d.key):
            return True, current, ""
        try:
            new = config_with(old, d.key, new_value)
        except ConfigError as err:
            return False, current, str(err)
        why = self._guard(old, new) if self._guard is not None else ""
        if why:
            return False, current, why
        if self._path is not None:
            try:
                update_config_file(self._path, old, new)
            except (OSError, ConfigError) as err:
                why = f"not saved: {err.strerror or err}" if isinstance(err, OSError) else str(err)
                log.warning("%s = %r refused, %s: %s", name, value, self._path, why)
                return False, current, why
        self._config = new
        if self._on_change is not None:
            self._on_change(old, new)
        return True, self._value(new, d), ""

    def _definition(self, name: str) -> ParamDef:
        try:
            return self._defs[name]
        except KeyError:
            raise KeyError(name) from None

    @staticmethod
    def _value(config: Config, d: ParamDef) -> float:
        raw = config_value(config, d.key)
        assert isinstance(raw, int | float)
        return float(raw)

    @staticmethod
    def _coerce(d: ParamDef, value: float, current: float) -> tuple[float | int, str]:
        """The setting's value for a PARAM_SET ``value`` (float from the wire), or why not."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            return 0, f"{value!r} is not a number"
        why = value_refusal(value, d.param_type)
        if why:
            return 0, why
        if d.param_type != MAV_PARAM_TYPE_REAL32:
            return int(value), ""
        if float32(value) == float32(current):
            return current, ""
        return shortest_float32_decimal(value), ""
