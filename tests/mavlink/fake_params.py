"""A small parameter table standing in for the configuration's (tests only).

Each parameter has a MAV_PARAM_TYPE and an inclusive range; a set outside the range (or NaN) is
refused and the old value kept. With a ``path`` the table is saved as JSON on every accepted set
and loaded at construction, so a restarted process sees the values set before.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

from payload_ctrl.mavlink.ids import MAV_PARAM_TYPE_INT32 as INT32
from payload_ctrl.mavlink.ids import MAV_PARAM_TYPE_REAL32 as REAL32
from payload_ctrl.mavlink.ids import MAV_PARAM_TYPE_UINT8 as UINT8

DEFAULTS: dict[str, tuple[int, float, float, float]] = {
    # name: (MAV_PARAM_TYPE, default, min, max)
    "ARM_A1_M": (REAL32, 0.1, 0.05, 0.5),
    "ARM_A2_M": (REAL32, 0.173, 0.05, 0.5),
    "STATUS_RATE_HZ": (REAL32, 10.0, 0.0, 50.0),
    "MAV_COMPID": (INT32, 50.0, 1.0, 255.0),
    "GRIP_INSTANCE": (UINT8, 1.0, 0.0, 255.0),
}


class FakeParams:
    """In-memory (optionally JSON-persisted) ParamStore."""

    def __init__(self, path: Path | None = None) -> None:
        self._path = path
        self._values = {name: spec[1] for name, spec in DEFAULTS.items()}
        if path is not None and path.exists():
            self._values.update(json.loads(path.read_text()))

    def names(self) -> Sequence[str]:
        return list(DEFAULTS)

    def get(self, name: str) -> float:
        return self._values[name]

    def param_type(self, name: str) -> int:
        return DEFAULTS[name][0]

    def set(self, name: str, value: float) -> tuple[bool, float, str]:
        ptype, _default, low, high = DEFAULTS[name]
        if not math.isfinite(value) or not low <= value <= high:
            return False, self._values[name], f"must be {low:g}..{high:g}"
        if ptype != REAL32 and not float(value).is_integer():
            return False, self._values[name], "must be a whole number"
        self._values[name] = float(value)
        if self._path is not None:
            self._path.write_text(json.dumps(self._values))
        return True, self._values[name], ""
