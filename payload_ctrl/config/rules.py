"""What a setting accepts, and the checks every :class:`~payload_ctrl.config.Config` passes.

A setting's :class:`Rule` rides in its dataclass field's metadata (:func:`about`). When a
``Config`` is made, :func:`check_fields` checks each value's type, finiteness and range, and
:func:`check_whole` the rules that tie settings together (a minimum below its maximum, distinct
servo ids, travel left inside the servo range, the parking pose inside the joint limits and the
work region, ...). A refusal is a :class:`payload_ctrl.errors.ConfigError` with the message
``"<dotted.key>: <reason>"``.

The helpers that read the section dataclasses' field types (:func:`hints`, :func:`is_section`,
:func:`is_boxes`, :func:`rule_of`) are here too: the loader, the key access and the dump walk the
same tree.
"""

from __future__ import annotations

import math
import typing
from collections.abc import Hashable
from dataclasses import dataclass, fields, is_dataclass
from functools import cache
from typing import TYPE_CHECKING, Any

from payload_ctrl.errors import ConfigError
from payload_ctrl.kinematics.arm import JointSpec
from payload_ctrl.kinematics.forward import forward
from payload_ctrl.vectors import Vec3

if TYPE_CHECKING:
    from payload_ctrl.config.schema import Config, RegionConfig

"""A 3-vector setting (x, y, z or j1, j2, j3), written as an array of 3 numbers."""
AXES = ("x", "y", "z")
PARK_CLEARANCE_M = 0.001
"""Least room (m) the region must leave around the parking pose's points along each axis: on a
face the path check (which needs its points a few um inside) refuses every way from it, so
nothing could move the arm, not even back to park."""
_RULE = "rule"


@dataclass(frozen=True, slots=True)
class Rule:
    """What a setting means and which values it takes (bounds are inclusive unless ``*_open``).

    Attributes
    ----------
    doc:
        One line for people: what the setting does, with its unit.
    lo, hi:
        Lowest and highest accepted number; None for no bound.
    lo_open, hi_open:
        True when the bound itself is refused (``lo < value`` rather than ``lo <= value``).
    choices:
        When not empty, the only accepted values.
    """

    doc: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[int | str, ...] = ()

    def refusal(self, value: float | str) -> str | None:
        """None when ``value`` is accepted, else why not (a phrase)."""
        if self.choices:
            if value not in self.choices:
                return f"{value!r} is not one of {', '.join(map(repr, self.choices))}"
            return None
        if isinstance(value, str):
            return None
        if self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo):
            return (
                f"{value!r} is {'not above' if self.lo_open else 'below'} the minimum {self.lo!r}"
            )
        if self.hi is not None and (value >= self.hi if self.hi_open else value > self.hi):
            return (
                f"{value!r} is {'not below' if self.hi_open else 'above'} the maximum {self.hi!r}"
            )
        return None

    def describe(self) -> str:
        """The accepted values in words, e.g. ``"0 < value <= 59"`` or ``"one of: -1, 1"``."""
        if self.choices:
            return "one of: " + ", ".join(
                f'"{c}"' if isinstance(c, str) else str(c) for c in self.choices
            )
        if self.lo is None and self.hi is None:
            return ""
        text = "value"
        if self.lo is not None:
            text = f"{_number(self.lo)} {'<' if self.lo_open else '<='} {text}"
        if self.hi is not None:
            text = f"{text} {'<' if self.hi_open else '<='} {_number(self.hi)}"
        return text


def _number(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else repr(x)


def about(
    doc: str,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    choices: tuple[int | str, ...] = (),
) -> dict[str, Rule]:
    """Field metadata: the setting's :class:`Rule` (inclusive bounds unless ``*_open``)."""
    return {_RULE: Rule(doc, lo, hi, lo_open, hi_open, choices)}


# ---------------------------------------------------------------- types of the fields


def hints(cls: Any) -> dict[str, Any]:
    """Resolved field types of a dataclass (the schema uses postponed annotations)."""
    return _resolved_hints(typing.cast(Hashable, cls))


@cache
def _resolved_hints(cls: Hashable) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def is_section(hint: Any) -> bool:
    """True when a field's type is a nested section (a dataclass)."""
    return isinstance(hint, type) and is_dataclass(hint)


def is_boxes(hint: Any) -> bool:
    """True when a field's type is a list of boxes (``tuple[BoxConfig, ...]``)."""
    args = typing.get_args(hint)
    return (
        typing.get_origin(hint) is tuple
        and len(args) == 2
        and args[1] is Ellipsis
        and is_section(args[0])
    )


def rule_of(cls: Any, name: str) -> Rule | None:
    """The :class:`Rule` of field ``name`` of the dataclass ``cls`` (None when it has none)."""
    for f in fields(cls):
        if f.name == name:
            rule = f.metadata.get(_RULE)
            return rule if isinstance(rule, Rule) else None
    return None


def type_name(value: object) -> str:
    """How a refusal names the type of ``value`` ("an integer", "a table", ...)."""
    names = {bool: "a boolean", int: "an integer", float: "a float", str: "a string"}
    names.update({list: "an array", tuple: "an array", dict: "a table"})
    return names.get(type(value), f"a {type(value).__name__}")


def error(key: str, reason: str) -> ConfigError:
    """The refusal of the setting at dotted ``key``: ``"<key>: <reason>"``."""
    return ConfigError(f"{key}: {reason}")


# ---------------------------------------------------------------- one value


def scalar_refusal(value: object, hint: Any, rule: Rule | None) -> str | None:
    """Why ``value`` cannot be a setting of type ``hint`` with ``rule``; None when it can."""
    if hint is bool:
        if not isinstance(value, bool):
            return f"expected a boolean, got {type_name(value)}"
        return None
    if hint is str:
        if not isinstance(value, str):
            return f"expected a string, got {type_name(value)}"
        if any(ord(c) < 0x20 or ord(c) == 0x7F for c in value):
            return "contains a control character"
    elif hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            return f"expected an integer, got {type_name(value)}"
    elif hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"expected a number, got {type_name(value)}"
        if not math.isfinite(value):
            return f"{value!r} is not a finite number"
    assert isinstance(value, int | float | str)
    return rule.refusal(value) if rule is not None else None


def check_fields(obj: object, prefix: str) -> None:
    """Type and range of every field of the dataclass ``obj``, recursively."""
    cls = type(obj)
    for f in fields(obj):  # type: ignore[arg-type]
        key = f"{prefix}{f.name}"
        value = getattr(obj, f.name)
        hint = hints(cls)[f.name]
        rule = rule_of(cls, f.name)
        if is_section(hint):
            if not isinstance(value, hint):
                raise error(key, f"expected {hint.__name__}, got {type_name(value)}")
            check_fields(value, f"{key}.")
        elif is_boxes(hint):
            if not isinstance(value, tuple):
                raise error(key, f"expected an array of tables, got {type_name(value)}")
            box_type = typing.get_args(hint)[0]
            for i, box in enumerate(value):
                if not isinstance(box, box_type):
                    raise error(f"{key}[{i}]", f"expected a box, got {type_name(box)}")
                check_fields(box, f"{key}[{i}].")
        elif hint == Vec3:
            if not (isinstance(value, tuple) and len(value) == 3):
                raise error(key, "expected an array of 3 numbers")
            for i, item in enumerate(value):
                why = scalar_refusal(item, float, rule)
                if why:
                    raise error(f"{key}[{i}]", why)
        else:
            why = scalar_refusal(value, hint, rule)
            if why:
                raise error(key, why)


# ---------------------------------------------------------------- whole-config rules


def _deg(x: float) -> str:
    return f"{math.degrees(x):.1f}"


def check_whole(config: Config) -> None:
    """The rules that tie settings together; raises ConfigError naming the first key broken."""
    arm = config.arm
    for n, j in enumerate(arm.joints, start=1):
        if n > 1 and j.d_m != 0.0:
            raise error(f"arm.j{n}.d_m", f"{j.d_m!r} is not 0 (the shoulder-elbow chain is planar)")
        if not j.min_deg < j.max_deg:
            raise error(f"arm.j{n}.min_deg", f"{j.min_deg!r} is not below max_deg {j.max_deg!r}")
    seen: dict[int, int] = {}
    for n, j in enumerate(arm.joints, start=1):
        if j.servo_id in seen:
            raise error(f"arm.j{n}.servo_id", f"{j.servo_id} is also joint {seen[j.servo_id]}'s id")
        seen[j.servo_id] = n
    specs = [
        JointSpec(
            0.0,
            j.a_m,
            j.d_m,
            j.min_rad,
            j.max_rad,
            j.max_speed_rad_s,
            j.servo_id,
            j.zero_tick,
            j.sign,
        )
        for j in arm.joints
    ]
    for n, spec in enumerate(specs, start=1):
        lo, hi = spec.effective_limits_rad()
        if not lo < hi:
            s_lo, s_hi = spec.servo_range_rad()
            raise error(
                f"arm.j{n}",
                f"travel {_deg(spec.min_rad)}..{_deg(spec.max_rad)} deg is outside the servo"
                f" range {_deg(s_lo)}..{_deg(s_hi)} deg (zero_tick {spec.zero_tick!r},"
                f" sign {spec.sign})",
            )
        q = arm.park_rad[n - 1]
        if not lo <= q <= hi:
            raise error(
                f"arm.park_deg[{n - 1}]",
                f"{arm.park_deg[n - 1]!r} deg is outside joint {n}'s travel"
                f" {_deg(lo)}..{_deg(hi)} deg (limits within the servo range)",
            )
    _check_boxes(config.region)
    model = config.to_arm_model()
    pose = forward(model, arm.park_rad)
    region = config.to_work_region()
    why = region.pose_violation(*pose)
    if why:
        raise error("region", f"leaves out the parking pose {arm.park_deg} deg: {why}")
    for axis in range(3):
        for step in (-PARK_CLEARANCE_M, PARK_CLEARANCE_M):
            moved = [_shifted(p, axis, step) for p in pose]
            if region.pose_violation(*moved):
                raise error(
                    "region",
                    f"passes within {PARK_CLEARANCE_M * 1e3:g} mm of the parking pose"
                    f" {arm.park_deg} deg: the arm could not be moved from it",
                )
    if config.mavlink.signing_required and not config.mavlink.signing_key_file:
        raise error("mavlink.signing_required", "true needs a signing_key_file")
    board = config.board
    if board.reconnect_min_s > board.reconnect_max_s:
        raise error(
            "board.reconnect_min_s",
            f"{board.reconnect_min_s!r} is above reconnect_max_s {board.reconnect_max_s!r}",
        )


def _check_boxes(region: RegionConfig) -> None:
    if not region.allowed:
        raise error("region.allowed", "needs at least one box")
    for name in ("allowed", "keep_out"):
        for i, box in enumerate(getattr(region, name)):
            for axis in range(3):
                if not box.lo[axis] < box.hi[axis]:
                    raise error(
                        f"region.{name}[{i}].lo[{axis}]",
                        f"{AXES[axis]} {box.lo[axis]!r} m is not below hi {box.hi[axis]!r} m",
                    )


def _shifted(p: Vec3, axis: int, by_m: float) -> Vec3:
    """``p`` moved ``by_m`` (m) along ``axis`` (0 x, 1 y, 2 z)."""
    return (p[0] + by_m * (axis == 0), p[1] + by_m * (axis == 1), p[2] + by_m * (axis == 2))
