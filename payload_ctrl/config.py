"""The configuration: every setting of payload-ctrl, its defaults, the TOML file and its checks.

A :class:`Config` is a tree of frozen dataclasses, one per section of the file (``[arm]``,
``[region]``, ``[mount]``, ``[mavlink]``, ``[board]``, ``[control]``, ``[filter]``, ``[log]``).
Units are in the key names (``min_deg``, ``a_m``, ``max_rpm``, ``status_hz``); the file and the
dataclasses hold the same numbers, and the ``to_*`` builders and ``*_rad`` properties give SI.

Defaults: the arm and the work region come from :func:`payload_ctrl.kinematics.default_arm` and
:func:`payload_ctrl.kinematics.default_region` (docs/kinematics.md), so there is one source of
truth; the rest are set here. A file overrides only what it names; a list of boxes given in the file
replaces the default list as a whole.

Every :class:`Config` is checked when it is made (``__post_init__``): types, finiteness, ranges and
the whole-config rules (a minimum below its maximum, distinct servo ids, travel left inside the
servo range, the parking pose inside the joint limits and the work region, ...). A refusal raises
:class:`payload_ctrl.errors.ConfigError` with the message ``"<dotted.key>: <reason>"``, e.g.
``"arm.j2.max_deg: 200.0 is above the maximum 180"``; nothing is half-applied.

Keys are written ``section.table.key`` with ``[i]`` for list and vector items, e.g.
``region.allowed[0].lo[2]`` is the z minimum of the first allowed box.
"""

from __future__ import annotations

import inspect
import math
import os
import re
import tomllib
import typing
from collections.abc import Hashable, Mapping
from dataclasses import dataclass, field, fields, is_dataclass, replace
from functools import cache
from pathlib import Path
from typing import Any

import tomlkit

from payload_ctrl.errors import ConfigError
from payload_ctrl.estimation.attitude import AttitudeFilterConfig
from payload_ctrl.kinematics.arm import (
    RPM_TO_RAD_S,
    ArmModel,
    JointSpec,
    default_arm,
)
from payload_ctrl.kinematics.choice import PHI_TIE_RAD
from payload_ctrl.kinematics.forward import forward
from payload_ctrl.kinematics.frames import Mount
from payload_ctrl.kinematics.region import Box, WorkRegion, default_region

Vec3 = tuple[float, float, float]

REGION_LIMIT_M = 2.0
"""Largest box coordinate accepted (m): the arm reaches 0.273 m, so more is a typing slip."""
MOUNT_LIMIT_M = 2.0
"""Largest mount offset accepted (m) on each axis."""
BAUD_RATES = (57600, 115200, 230400, 460800, 921600, 1000000)
"""UART speeds accepted (bit/s): standard rates fast enough for the board's 20 Hz status (32-byte
frames) and commands at the 100 Hz hold rate (19-byte frames), about 2.6 kB/s together."""
_AXES = ("x", "y", "z")
_RULE = "rule"


# ---------------------------------------------------------------- what a setting accepts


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


def _about(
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


# ---------------------------------------------------------------- defaults from the kinematics


def _from_si(value: float, unit: float) -> float:
    """``value / unit`` rounded to 12 significant digits, so radians(100 deg) reads back as 100."""
    return float(f"{value / unit:.12g}")


_ONE_DEG = math.radians(1.0)


def _joint_defaults(index: int) -> JointConfig:
    j = default_arm().joints[index]
    return JointConfig(
        a_m=j.a_m,
        d_m=j.d_m,
        min_deg=_from_si(j.min_rad, _ONE_DEG),
        max_deg=_from_si(j.max_rad, _ONE_DEG),
        max_rpm=_from_si(j.max_speed_rad_s, RPM_TO_RAD_S),
        servo_id=j.servo_id,
        zero_tick=j.zero_tick,
        sign=j.sign,
    )


def _park_defaults() -> Vec3:
    q = default_arm().park_rad
    return (_from_si(q[0], _ONE_DEG), _from_si(q[1], _ONE_DEG), _from_si(q[2], _ONE_DEG))


def _boxes(boxes: tuple[Box, ...]) -> tuple[BoxConfig, ...]:
    return tuple(BoxConfig(name=b.name, lo=b.lo, hi=b.hi) for b in boxes)


# ---------------------------------------------------------------- the sections


@dataclass(frozen=True, slots=True)
class JointConfig:
    """One joint: DH geometry, travel and speed limits, servo calibration.

    The DH twist alpha is the arm's structure (pi/2, 0, 0), not a setting. The kinematics model a
    planar shoulder-elbow chain, so ``d_m`` of joints 2 and 3 must be 0.
    """

    a_m: float = field(metadata=_about("DH link length a (m)", 0.001, 1.0))
    d_m: float = field(metadata=_about("DH offset d (m); must be 0 for joints 2 and 3", -1.0, 1.0))
    min_deg: float = field(metadata=_about("lower travel limit of the mechanism (deg)", -180, 180))
    max_deg: float = field(metadata=_about("upper travel limit of the mechanism (deg)", -180, 180))
    max_rpm: float = field(
        metadata=_about("servo speed limit (rpm); an AX-12A turns 59 rpm unloaded at 12 V", 1, 59)
    )
    servo_id: int = field(metadata=_about("Dynamixel id of the joint's servo", 0, 253))
    zero_tick: float = field(metadata=_about("servo tick at joint angle 0 (512 = centre)", 0, 1023))
    sign: int = field(
        metadata=_about("+1: the servo turns with the joint; -1: mounted reversed", choices=(-1, 1))
    )

    @property
    def min_rad(self) -> float:
        """Lower travel limit (rad)."""
        return math.radians(self.min_deg)

    @property
    def max_rad(self) -> float:
        """Upper travel limit (rad)."""
        return math.radians(self.max_deg)

    @property
    def max_speed_rad_s(self) -> float:
        """Speed limit (rad/s)."""
        return self.max_rpm * RPM_TO_RAD_S


@dataclass(frozen=True, slots=True)
class ArmConfig:
    """The arm: joints j1 (base yaw), j2 (shoulder), j3 (elbow) and the parking pose.

    Effective travel is each joint's limits intersected with the servo's 300-degree range under
    its calibration (docs/kinematics.md); with the servo centred at joint 0, joint 1 turns only
    +-150 deg.
    """

    j1: JointConfig = field(default_factory=lambda: _joint_defaults(0))
    j2: JointConfig = field(default_factory=lambda: _joint_defaults(1))
    j3: JointConfig = field(default_factory=lambda: _joint_defaults(2))
    park_deg: Vec3 = field(
        default_factory=_park_defaults,
        metadata=_about("parking pose: joint angles j1, j2, j3 (deg)", -180, 180),
    )

    @property
    def joints(self) -> tuple[JointConfig, JointConfig, JointConfig]:
        """The three joints in order."""
        return (self.j1, self.j2, self.j3)

    @property
    def park_rad(self) -> Vec3:
        """Parking pose (rad)."""
        p = self.park_deg
        return (math.radians(p[0]), math.radians(p[1]), math.radians(p[2]))

    def to_arm_model(self) -> ArmModel:
        """The kinematics model of this arm (SI units); the DH twists are the thesis arm's."""
        specs = [
            JointSpec(
                alpha_rad=structure.alpha_rad,
                a_m=j.a_m,
                d_m=j.d_m,
                min_rad=j.min_rad,
                max_rad=j.max_rad,
                max_speed_rad_s=j.max_speed_rad_s,
                servo_id=j.servo_id,
                zero_tick=j.zero_tick,
                sign=j.sign,
            )
            for j, structure in zip(self.joints, default_arm().joints, strict=True)
        ]
        return ArmModel(joints=(specs[0], specs[1], specs[2]), park_rad=self.park_rad)


_CORNER_M = (-REGION_LIMIT_M, REGION_LIMIT_M)


@dataclass(frozen=True, slots=True)
class BoxConfig:
    """An axis-aligned box in the arm base frame (X forward, Y right, Z down)."""

    name: str = field(default="", metadata=_about("a name for messages"))
    lo: Vec3 = field(default=(0.0, 0.0, 0.0), metadata=_about("low corner x, y, z (m)", *_CORNER_M))
    hi: Vec3 = field(
        default=(0.0, 0.0, 0.0), metadata=_about("high corner x, y, z (m)", *_CORNER_M)
    )

    def to_box(self) -> Box:
        """The kinematics box."""
        return Box(self.lo, self.hi, self.name)


@dataclass(frozen=True, slots=True)
class RegionConfig:
    """The work region, fixed to the vehicle body (arm base frame, metres).

    The arm stays inside the union of the allowed boxes and touches no keep-out box: the
    end-effector, the joint-3 centre and both links are checked.
    """

    allowed: tuple[BoxConfig, ...] = field(
        default_factory=lambda: _boxes(default_region().allowed),
        metadata=_about("allowed boxes, [[region.allowed]] tables; at least one"),
    )
    keep_out: tuple[BoxConfig, ...] = field(
        default_factory=lambda: _boxes(default_region().keep_out),
        metadata=_about("keep-out boxes, [[region.keep_out]] tables like the allowed boxes"),
    )

    def to_work_region(self) -> WorkRegion:
        """The kinematics work region."""
        return WorkRegion(
            allowed=tuple(b.to_box() for b in self.allowed),
            keep_out=tuple(b.to_box() for b in self.keep_out),
        )


@dataclass(frozen=True, slots=True)
class MountConfig:
    """Pose of the arm base in the vehicle body frame (FRD): p_body = R(rpy) p_arm + offset."""

    offset_m: Vec3 = field(
        default=(0.0, 0.0, 0.0),
        metadata=_about("arm base in the body frame x, y, z (m)", -MOUNT_LIMIT_M, MOUNT_LIMIT_M),
    )
    rpy_deg: Vec3 = field(
        default=(0.0, 0.0, 0.0),
        metadata=_about("arm base rotation in the body frame: roll, pitch, yaw (deg)", -180, 180),
    )

    def to_mount(self) -> Mount:
        """The kinematics mount."""
        r, p, y = (math.radians(v) for v in self.rpy_deg)
        return Mount.from_rpy(self.offset_m, r, p, y)


@dataclass(frozen=True, slots=True)
class MavlinkConfig:
    """The MAVLink link: connection, identity, rates and signing."""

    url: str = field(
        default="udpin:0.0.0.0:14550",
        metadata=_about("pymavlink connection (udpin:, udpout:, tcp:, tcpin:, DEVICE,BAUD)"),
    )
    sysid: int = field(
        default=0,
        metadata=_about("system id; 0 = the autopilot's, once exactly one is heard", 0, 255),
    )
    compid: int = field(
        default=50,
        metadata=_about(
            "component id (50 = MAV_COMP_ID_USER26, see docs/mavlink.md; not 1-6)", 7, 255
        ),
    )
    gripper_instance: int = field(
        default=1,
        metadata=_about("MAV_CMD_DO_GRIPPER gripper number also obeyed (0 = none)", 0, 255),
    )
    heartbeat_hz: float = field(default=1.0, metadata=_about("HEARTBEAT rate (Hz)", 0.5, 10))
    status_hz: float = field(default=10.0, metadata=_about("status message rate (Hz)", 0.2, 100))
    statustext_max_hz: float = field(
        default=5.0,
        metadata=_about("most STATUSTEXT a second; more are counted, not sent", 0.5, 50),
    )
    signing_key_file: str = field(
        default="", metadata=_about("MAVLink 2 signing key file; empty = no signing")
    )
    signing_required: bool = field(
        default=False, metadata=_about("refuse unsigned packets (needs signing_key_file)")
    )
    gripper_ack: str = field(
        default="final",
        metadata=_about(
            "DO_GRIPPER answers: final = the result only (MAVSDK), progress = IN_PROGRESS first",
            choices=("final", "progress"),
        ),
    )
    param_encoding: str = field(
        default="auto",
        metadata=_about(
            "integer parameters: auto = C-cast with ArduPilot, else bytewise",
            choices=("auto", "bytewise", "c_cast"),
        ),
    )


@dataclass(frozen=True, slots=True)
class BoardConfig:
    """The control board's UART."""

    url: str = field(default="/dev/ttyUSB0", metadata=_about("serial device or pyserial URL"))
    baud: int = field(
        default=115200,
        metadata=_about(
            "UART speed (bit/s); the board firmware's (115200 as shipped)", choices=BAUD_RATES
        ),
    )
    status_timeout_s: float = field(
        default=0.5, metadata=_about("no board status for this long (s): link lost", 0.2, 5)
    )
    reconnect_min_s: float = field(
        default=0.5, metadata=_about("first wait before reopening a lost port (s)", 0.1, 10)
    )
    reconnect_max_s: float = field(
        default=5.0, metadata=_about("longest wait between reopen attempts (s)", 0.1, 10)
    )
    allow_firmware_without_info: bool = field(
        default=False,
        metadata=_about(
            "run a board firmware older than 1.1.0 (no INFO): its servo ids and models unchecked"
        ),
    )


@dataclass(frozen=True, slots=True)
class ControlConfig:
    """The controller: attitude freshness, tilt, hold and arrival tolerances."""

    attitude_stale_s: float = field(
        default=0.5, metadata=_about("attitude older than this (s) refuses level moves", 0.05, 1)
    )
    tilt_limit_deg: float = field(
        default=30.0, metadata=_about("vehicle tilt above this (deg) refuses moves", 1, 60)
    )
    hold_rate_hz: float = field(
        default=20.0, metadata=_about("re-solve rate while holding a point (Hz)", 5, 100)
    )
    move_tolerance_deg: float = field(
        default=2.0, metadata=_about("arrived when every joint is this close (deg)", 0.5, 10)
    )
    phi_tie_deg: float = field(
        default_factory=lambda: _from_si(PHI_TIE_RAD, _ONE_DEG),
        metadata=_about("ground angles this close (deg) tie; the shorter travel wins", 0, 45),
    )

    @property
    def tilt_limit_rad(self) -> float:
        """Tilt limit (rad)."""
        return math.radians(self.tilt_limit_deg)

    @property
    def move_tolerance_rad(self) -> float:
        """Arrival tolerance per joint (rad)."""
        return math.radians(self.move_tolerance_deg)

    @property
    def phi_tie_rad(self) -> float:
        """Ground-angle tie tolerance (rad)."""
        return math.radians(self.phi_tie_deg)


@dataclass(frozen=True, slots=True)
class FilterConfig:
    """The attitude filter's roll and pitch tuning, in degrees (docs/attitude-filter.md).

    The defaults are the filter's own (``AttitudeFilterConfig``) rounded to three digits; yaw
    keeps the filter's defaults.
    """

    angle_noise_deg: float = field(
        default=0.859,
        metadata=_about("roll/pitch measurement noise, vibration included (deg)", 0.01, 45),
    )
    rate_noise_deg_s: float = field(
        default=4.58, metadata=_about("angular rate measurement noise (deg/s)", 0.01, 1000)
    )
    accel_noise_deg_s2: float = field(
        default=229.0,
        metadata=_about("process noise: roll/pitch angular acceleration (deg/s^2)", 0.1, 10000),
    )
    gate_sigma: float = field(
        default=3.89, metadata=_about("refuse samples this many deviations off (sigma)", 1, 8)
    )

    def to_filter_config(self) -> AttitudeFilterConfig:
        """The filter's tuning in SI units; the gate as the probability that sigma bounds."""
        return AttitudeFilterConfig(
            roll_pitch_accel_std_rad_s2=math.radians(self.accel_noise_deg_s2),
            roll_pitch_std_rad=math.radians(self.angle_noise_deg),
            rate_std_rad_s=math.radians(self.rate_noise_deg_s),
            gate_probability=math.erf(self.gate_sigma / math.sqrt(2.0)),
        )


@dataclass(frozen=True, slots=True)
class LogConfig:
    """Recording and logging."""

    tlog_path: str = field(
        default="payload-ctrl.tlog", metadata=_about("recording file (.tlog); empty = none")
    )
    flush_interval_s: float = field(
        default=0.5, metadata=_about("the recording is flushed this often (s)", 0.01, 1)
    )
    verbosity: str = field(
        default="info",
        metadata=_about("log level", choices=("debug", "info", "warning", "error")),
    )
    json_lines: bool = field(default=False, metadata=_about("log as JSON lines, not text"))


@dataclass(frozen=True, slots=True)
class Config:
    """The whole configuration; checked as a whole when made (raises ConfigError)."""

    arm: ArmConfig = field(default_factory=ArmConfig)
    region: RegionConfig = field(default_factory=RegionConfig)
    mount: MountConfig = field(default_factory=MountConfig)
    mavlink: MavlinkConfig = field(default_factory=MavlinkConfig)
    board: BoardConfig = field(default_factory=BoardConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    log: LogConfig = field(default_factory=LogConfig)

    def __post_init__(self) -> None:
        _check_fields(self, "")
        _check_whole(self)

    def to_arm_model(self) -> ArmModel:
        """The kinematics arm model (SI units)."""
        return self.arm.to_arm_model()

    def to_work_region(self) -> WorkRegion:
        """The kinematics work region."""
        return self.region.to_work_region()

    def to_mount(self) -> Mount:
        """The kinematics mount pose."""
        return self.mount.to_mount()


def default_config() -> Config:
    """The embedded defaults (docs/configuration.md)."""
    return Config()


# ---------------------------------------------------------------- types of the fields

_BOXES = tuple[BoxConfig, ...]


def _hints(cls: Any) -> dict[str, Any]:
    """Resolved field types of a dataclass (the module uses postponed annotations)."""
    return _resolved_hints(typing.cast(Hashable, cls))


@cache
def _resolved_hints(cls: Hashable) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _is_section(hint: Any) -> bool:
    """True when a field's type is a nested section (a dataclass)."""
    return isinstance(hint, type) and is_dataclass(hint)


def _rule(cls: Any, name: str) -> Rule | None:
    for f in fields(cls):
        if f.name == name:
            rule = f.metadata.get(_RULE)
            return rule if isinstance(rule, Rule) else None
    return None


def _type_name(value: object) -> str:
    names = {bool: "a boolean", int: "an integer", float: "a float", str: "a string"}
    names.update({list: "an array", tuple: "an array", dict: "a table"})
    return names.get(type(value), f"a {type(value).__name__}")


def _scalar_refusal(value: object, hint: Any, rule: Rule | None) -> str | None:
    """Why ``value`` cannot be a setting of type ``hint`` with ``rule``; None when it can."""
    if hint is bool:
        if not isinstance(value, bool):
            return f"expected a boolean, got {_type_name(value)}"
        return None
    if hint is str:
        if not isinstance(value, str):
            return f"expected a string, got {_type_name(value)}"
        if any(ord(c) < 0x20 or ord(c) == 0x7F for c in value):
            return "contains a control character"
    elif hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            return f"expected an integer, got {_type_name(value)}"
    elif hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"expected a number, got {_type_name(value)}"
        if not math.isfinite(value):
            return f"{value!r} is not a finite number"
    assert isinstance(value, int | float | str)
    return rule.refusal(value) if rule is not None else None


def _check_fields(obj: object, prefix: str) -> None:
    """Type and range of every field of the dataclass ``obj``, recursively."""
    cls = type(obj)
    for f in fields(obj):  # type: ignore[arg-type]
        key = f"{prefix}{f.name}"
        value = getattr(obj, f.name)
        hint = _hints(cls)[f.name]
        rule = _rule(cls, f.name)
        if _is_section(hint):
            if not isinstance(value, hint):
                raise _error(key, f"expected {hint.__name__}, got {_type_name(value)}")
            _check_fields(value, f"{key}.")
        elif hint == _BOXES:
            if not isinstance(value, tuple):
                raise _error(key, f"expected an array of tables, got {_type_name(value)}")
            for i, box in enumerate(value):
                if not isinstance(box, BoxConfig):
                    raise _error(f"{key}[{i}]", f"expected a box, got {_type_name(box)}")
                _check_fields(box, f"{key}[{i}].")
        elif hint == Vec3:
            if not (isinstance(value, tuple) and len(value) == 3):
                raise _error(key, "expected an array of 3 numbers")
            for i, item in enumerate(value):
                why = _scalar_refusal(item, float, rule)
                if why:
                    raise _error(f"{key}[{i}]", why)
        else:
            why = _scalar_refusal(value, hint, rule)
            if why:
                raise _error(key, why)


def _error(key: str, reason: str) -> ConfigError:
    return ConfigError(f"{key}: {reason}")


# ---------------------------------------------------------------- whole-config rules


def _deg(x: float) -> str:
    return f"{math.degrees(x):.1f}"


def _check_whole(config: Config) -> None:
    """The rules that tie settings together; raises ConfigError naming the first key broken."""
    arm = config.arm
    for n, j in enumerate(arm.joints, start=1):
        if n > 1 and j.d_m != 0.0:
            raise _error(
                f"arm.j{n}.d_m", f"{j.d_m!r} is not 0 (the shoulder-elbow chain is planar)"
            )
        if not j.min_deg < j.max_deg:
            raise _error(f"arm.j{n}.min_deg", f"{j.min_deg!r} is not below max_deg {j.max_deg!r}")
    seen: dict[int, int] = {}
    for n, j in enumerate(arm.joints, start=1):
        if j.servo_id in seen:
            raise _error(
                f"arm.j{n}.servo_id", f"{j.servo_id} is also joint {seen[j.servo_id]}'s id"
            )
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
            raise _error(
                f"arm.j{n}",
                f"travel {_deg(spec.min_rad)}..{_deg(spec.max_rad)} deg is outside the servo"
                f" range {_deg(s_lo)}..{_deg(s_hi)} deg (zero_tick {spec.zero_tick!r},"
                f" sign {spec.sign})",
            )
        q = arm.park_rad[n - 1]
        if not lo <= q <= hi:
            raise _error(
                f"arm.park_deg[{n - 1}]",
                f"{arm.park_deg[n - 1]!r} deg is outside joint {n}'s travel"
                f" {_deg(lo)}..{_deg(hi)} deg (limits within the servo range)",
            )
    _check_boxes(config.region)
    model = config.to_arm_model()
    pose = forward(model, arm.park_rad)
    why = config.to_work_region().pose_violation(*pose)
    if why:
        raise _error("region", f"leaves out the parking pose {arm.park_deg} deg: {why}")
    if config.mavlink.signing_required and not config.mavlink.signing_key_file:
        raise _error("mavlink.signing_required", "true needs a signing_key_file")
    board = config.board
    if board.reconnect_min_s > board.reconnect_max_s:
        raise _error(
            "board.reconnect_min_s",
            f"{board.reconnect_min_s!r} is above reconnect_max_s {board.reconnect_max_s!r}",
        )


def _check_boxes(region: RegionConfig) -> None:
    if not region.allowed:
        raise _error("region.allowed", "needs at least one box")
    for name in ("allowed", "keep_out"):
        for i, box in enumerate(getattr(region, name)):
            for axis in range(3):
                if not box.lo[axis] < box.hi[axis]:
                    raise _error(
                        f"region.{name}[{i}].lo[{axis}]",
                        f"{_AXES[axis]} {box.lo[axis]!r} m is not below hi {box.hi[axis]!r} m",
                    )


# ---------------------------------------------------------------- reading


def load_config(path: str | os.PathLike[str] | None) -> Config:
    """The configuration in the TOML file at ``path`` over the defaults; the defaults when None.

    Raises
    ------
    ConfigError
        The file cannot be read, is not TOML, or a value is refused (the message names the key).
    """
    if path is None:
        return default_config()
    try:
        data = Path(path).read_bytes()
    except OSError as err:
        raise _error(os.fspath(path), f"cannot read ({err.strerror or err})") from None
    source = os.fspath(path)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise _error(source, "not UTF-8 text") from None
    table = parse_toml(text, source)
    if not table:
        raise _error(source, "sets no setting (empty or cut short?); without --config the"
                     " defaults apply")  # fmt: skip
    lines = text.splitlines()
    if lines and lines[0] == DUMP_FIRST_LINE and DUMP_LAST_LINE not in lines:
        raise _error(source, f"cut short: a dump ends with the line {DUMP_LAST_LINE!r}")
    return config_from_mapping(table)


def parse_toml(text: str, source: str = "<text>") -> dict[str, Any]:
    """The TOML table of ``text``; ConfigError naming ``source`` when it is not valid TOML."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise _error(source, f"not valid TOML ({err})") from None
    except RecursionError:
        raise _error(source, "not valid TOML (nested too deeply)") from None


def load_config_text(text: str, source: str = "<text>", base: Config | None = None) -> Config:
    """The configuration in TOML ``text`` over ``base`` (the defaults when None); ``source``
    names it in errors."""
    return config_from_mapping(parse_toml(text, source), base)


def config_from_mapping(table: Mapping[str, object], base: Config | None = None) -> Config:
    """The configuration of a parsed TOML table over ``base`` (the defaults when None)."""
    result = _merge(base if base is not None else default_config(), table, "")
    assert isinstance(result, Config)
    return result


def _merge(base: object, table: object, prefix: str) -> object:
    """``base`` (a section dataclass) with the keys of ``table`` applied, parsed by field type."""
    cls = type(base)
    where = prefix.rstrip(".") or "the file"
    if not isinstance(table, Mapping):
        raise _error(where, f"expected a table, got {_type_name(table)}")
    hints = _hints(cls)
    changes: dict[str, object] = {}
    for name, raw in table.items():
        key = f"{prefix}{name}"
        if name not in hints:
            known = ", ".join(f.name for f in fields(base))  # type: ignore[arg-type]
            raise _error(key, f"unknown key (known here: {known})")
        hint = hints[name]
        if _is_section(hint):
            changes[name] = _merge(getattr(base, name), raw, f"{key}.")
        elif hint == _BOXES:
            changes[name] = _parse_boxes(raw, key)
        elif hint == Vec3:
            changes[name] = _parse_vec3(raw, key)
        else:
            changes[name] = _parse_scalar(raw, hint, key)
    return replace(base, **changes) if changes else base  # type: ignore[type-var]


def _parse_scalar(raw: object, hint: Any, key: str) -> object:
    if hint is float and isinstance(raw, int) and not isinstance(raw, bool):
        try:
            return float(raw)
        except OverflowError:
            raise _error(key, f"{raw} is not a finite number") from None
    why = _scalar_refusal(raw, hint, None)
    if why:
        raise _error(key, why)
    return raw


def _parse_vec3(raw: object, key: str) -> Vec3:
    if not isinstance(raw, list) or len(raw) != 3:
        got = f"{len(raw)} items" if isinstance(raw, list) else _type_name(raw)
        raise _error(key, f"expected an array of 3 numbers, got {got}")
    x, y, z = (_parse_scalar(v, float, f"{key}[{i}]") for i, v in enumerate(raw))
    assert isinstance(x, float) and isinstance(y, float) and isinstance(z, float)
    return (x, y, z)


def _parse_boxes(raw: object, key: str) -> tuple[BoxConfig, ...]:
    if not isinstance(raw, list):
        raise _error(key, f"expected an array of tables, got {_type_name(raw)}")
    boxes = []
    for i, item in enumerate(raw):
        item_key = f"{key}[{i}]"
        if not isinstance(item, Mapping):
            raise _error(item_key, f"expected a table, got {_type_name(item)}")
        for needed in ("lo", "hi"):
            if needed not in item:
                raise _error(f"{item_key}.{needed}", "missing")
        box = _merge(BoxConfig(), item, f"{item_key}.")
        assert isinstance(box, BoxConfig)
        boxes.append(box)
    return tuple(boxes)


# ---------------------------------------------------------------- one setting by its key

_SEGMENT = re.compile(r"^([a-z_0-9]+)((?:\[\d+\])*)$")
_INDEX = re.compile(r"\[(\d+)\]")


def _parse_key(key: str) -> list[str | int]:
    parts: list[str | int] = []
    for segment in key.split("."):
        m = _SEGMENT.match(segment)
        if not m:
            raise _error(key, "not a configuration key")
        parts.append(m.group(1))
        parts.extend(int(i) for i in _INDEX.findall(m.group(2)))
    return parts


def config_value(config: Config, key: str) -> object:
    """The value at dotted ``key`` (e.g. ``"arm.j1.max_deg"``, ``"region.allowed[0].lo[2]"``).

    Raises
    ------
    ConfigError
        No such key.
    """
    value: object = config
    for part in _parse_key(key):
        try:
            if isinstance(part, int):
                if not isinstance(value, tuple):
                    raise LookupError
                value = value[part]
            else:
                if not is_dataclass(value) or part not in _hints(type(value)):
                    raise LookupError
                value = getattr(value, part)
        except LookupError:
            raise _error(key, "no such key") from None
    return value


def config_with(config: Config, key: str, value: object) -> Config:
    """A copy of ``config`` with the setting at ``key`` set to ``value``, checked as a whole.

    Raises
    ------
    ConfigError
        No such key, or the resulting configuration is refused (the message names the key).
    """
    config_value(config, key)  # the key exists
    parts = _parse_key(key)

    def put(node: object, rest: list[str | int]) -> object:
        if not rest:
            return value
        head, tail = rest[0], rest[1:]
        if isinstance(head, int):
            assert isinstance(node, tuple)
            items = list(node)
            items[head] = put(items[head], tail)
            return tuple(items)
        return replace(node, **{head: put(getattr(node, head), tail)})  # type: ignore[type-var]

    result = put(config, parts)
    assert isinstance(result, Config)
    return result


def config_items(config: Config) -> dict[str, object]:
    """Every setting as ``{dotted key: value}``, in file order (vectors whole, boxes by index).

    Handy to log the configuration in force or to list what differs between two of them.
    """
    items: dict[str, object] = {}

    def walk(node: object, prefix: str) -> None:
        hints = _hints(type(node))
        for f in fields(node):  # type: ignore[arg-type]
            value = getattr(node, f.name)
            key = f"{prefix}{f.name}"
            if _is_section(hints[f.name]):
                walk(value, f"{key}.")
            elif hints[f.name] == _BOXES:
                if not value:
                    items[key] = ()
                for i, box in enumerate(value):
                    walk(box, f"{key}[{i}].")
            else:
                items[key] = value

    walk(config, "")
    return items


def setting_rule(key: str) -> tuple[Any, Rule | None]:
    """The type and :class:`Rule` of the setting at dotted ``key`` (vector items: the vector's).

    Raises
    ------
    ConfigError
        No such key.
    """
    cls: Any = Config
    hint: Any = Config
    rule: Rule | None = None
    for part in _parse_key(key):
        if isinstance(part, int):
            if hint == Vec3:
                hint = float
            elif hint == _BOXES:
                hint = cls = BoxConfig
            else:
                raise _error(key, "no such key")
            continue
        if not (is_dataclass(cls) and part in _hints(cls)):
            raise _error(key, "no such key")
        hint = _hints(cls)[part]
        rule = _rule(cls, part)
        cls = hint
    return hint, rule


# ---------------------------------------------------------------- writing

DUMP_FIRST_LINE = (
    "# payload-ctrl configuration, as `config --dump` writes it; a line marks its end."
)
DUMP_LAST_LINE = "# end of the payload-ctrl configuration"
"""The first and last lines of a dump: a file that has the first and not the last is cut short."""
_HEADER = """\
Units are in the key names: _m metres, _deg degrees, _s seconds, _hz hertz, _rpm revolutions
a minute. A file may name only the keys it changes; the rest keep these defaults. A list of
boxes given in a file replaces the default list. See docs/configuration.md."""


def comment_lines(text: str) -> list[str]:
    """``text`` as ``# ...`` lines, one per line of text (blank lines become a bare ``#``)."""
    return [f"# {line}".rstrip() for line in text.splitlines()]


def dump_toml(config: Config, *, comments: bool = True) -> str:
    """``config`` as TOML that :func:`load_config_text` reads back to an equal Config.

    Every key is written; with ``comments`` each one has a comment with its meaning and range.
    """
    lines: list[str] = [DUMP_FIRST_LINE, *comment_lines(_HEADER)] if comments else []
    for f in fields(config):
        _emit_table(lines, f.name, getattr(config, f.name), comments)
    if comments:
        lines += ["", DUMP_LAST_LINE]
    return "\n".join(lines).lstrip("\n") + "\n"


def _doc_of(cls: type) -> str:
    return inspect.cleandoc(cls.__doc__ or "").split("\n\n")[0]


def _key_comment(rule: Rule | None) -> list[str]:
    if rule is None:
        return []
    text = rule.doc
    if rule.describe():
        text += f" [{rule.describe()}]"
    return comment_lines(text)


def _emit_table(lines: list[str], path: str, obj: object, comments: bool) -> None:
    cls = type(obj)
    lines.append("")
    if comments:
        lines.extend(comment_lines(_doc_of(cls)))
    lines.append(f"[{path}]")
    _emit_keys(lines, obj, comments)
    for f in fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        if _is_section(_hints(cls)[f.name]):
            _emit_table(lines, f"{path}.{f.name}", value, comments)
        elif _hints(cls)[f.name] == _BOXES and value:
            lines.append("")
            if comments:
                lines.extend(_key_comment(_rule(cls, f.name)))
                lines.extend(_box_key_comments())
            for box in value:
                lines.append(f"[[{path}.{f.name}]]")
                _emit_keys(lines, box, False)


def _box_key_comments() -> list[str]:
    out = []
    for f in fields(BoxConfig):
        rule = _rule(BoxConfig, f.name)
        assert rule is not None
        bounds = f" [{rule.describe()}]" if rule.describe() else ""
        out.append(f"#   {f.name}: {rule.doc}{bounds}")
    return out


def _emit_keys(lines: list[str], obj: object, comments: bool) -> None:
    """The plain keys of a table (values and vectors; an empty box list as ``[]``)."""
    cls = type(obj)
    for f in fields(obj):  # type: ignore[arg-type]
        hint = _hints(cls)[f.name]
        value = getattr(obj, f.name)
        if _is_section(hint) or (hint == _BOXES and value):
            continue
        if comments:
            lines.extend(_key_comment(_rule(cls, f.name)))
        lines.append(f"{tomlkit.key(f.name).as_string()} = {toml_value(value)}")


def toml_value(value: object) -> str:
    """One setting's value as TOML (tomlkit's rendering: floats in their shortest form)."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"{value!r} is not a finite number")
    return str(tomlkit.item(list(value) if isinstance(value, tuple) else value).as_string())
