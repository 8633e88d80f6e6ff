"""The settings of payload-ctrl as frozen dataclasses, one per section of the TOML file.

A :class:`Config` holds the sections ``[arm]``, ``[region]``, ``[mount]``, ``[mavlink]``,
``[board]``, ``[control]``, ``[filter]``, ``[log]``. Units are in the key names (``min_deg``,
``a_m``, ``max_rpm``, ``status_hz``); the file and the dataclasses hold the same numbers, and the
``to_*`` builders and ``*_rad`` properties give SI.

Defaults: the arm and the work region come from :func:`payload_ctrl.kinematics.default_arm` and
:func:`payload_ctrl.kinematics.default_region` (docs/kinematics.md), so there is one source of
truth; the rest are set here. Each field's metadata holds its
:class:`~payload_ctrl.config.rules.Rule` (what it means, which values it takes); every
:class:`Config` is checked when it is made (:mod:`payload_ctrl.config.rules`), so nothing is
half-applied.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from statistics import NormalDist

from payload_ctrl.config.rules import about, check_fields, check_whole
from payload_ctrl.estimation.attitude import AttitudeFilterConfig
from payload_ctrl.kinematics.arm import (
    RPM_TO_RAD_S,
    ArmModel,
    JointSpec,
    default_arm,
)
from payload_ctrl.kinematics.choice import PHI_TIE_RAD
from payload_ctrl.kinematics.frames import Mount
from payload_ctrl.kinematics.region import Box, WorkRegion, default_region
from payload_ctrl.mavlink.ids import DEFAULT_COMPID
from payload_ctrl.vectors import Vec3

REGION_LIMIT_M = 2.0
"""Largest box coordinate accepted (m): the arm reaches 0.273 m, so more is a typing slip."""
MOUNT_LIMIT_M = 2.0
"""Largest mount offset accepted (m) on each axis."""
BAUD_RATES = (57600, 115200, 230400, 460800, 921600, 1000000)
"""UART speeds accepted (bit/s): standard rates fast enough for the board's 20 Hz status (32-byte
frames) and commands at the 100 Hz hold rate (19-byte frames), about 2.6 kB/s together."""


# ---------------------------------------------------------------- defaults from the kinematics


def _shortest(value: float, to_si: Callable[[float], float], guess: float) -> float:
    """The shortest decimal near ``guess`` that ``to_si`` turns back into exactly ``value``
    (``guess`` itself when none does), so radians(100 deg) reads as 100 and 4 rad/s^2 as
    229.1831180523293 deg/s^2, and each gives back the SI value to the last bit."""
    for digits in range(1, 18):
        candidate = float(f"{guess:.{digits}g}")
        if to_si(candidate) == value:
            return candidate
    return guess


def _from_si(value: float, unit: float) -> float:
    """``value`` (SI) in ``unit``: the shortest decimal that times ``unit`` gives ``value``."""
    return _shortest(value, lambda v: v * unit, value / unit)


def _gate_probability(sigma: float) -> float:
    """The probability that a normal deviate is within ``sigma`` standard deviations."""
    return math.erf(sigma / math.sqrt(2.0))


def _gate_sigma(probability: float) -> float:
    """The ``sigma`` whose :func:`_gate_probability` is ``probability``."""
    guess = NormalDist().inv_cdf(0.5 + 0.5 * probability)
    return _shortest(probability, _gate_probability, guess)


_ONE_DEG = math.radians(1.0)

TARGET_NOISE_M = 0.01
"""A streamed target's position noise, per axis (m): a camera's 4 mm on the bench with room for a
worse one (docs/missions.md)."""

ROLL_PITCH_STD_RAD = 0.015
"""Attitude filter: roll and pitch measurement noise, vibration included (rad; the reasons for
this and the next three are in docs/attitude-filter.md)."""
RATE_STD_RAD_S = 0.08
"""Attitude filter: angular rate measurement noise (rad/s)."""
ROLL_PITCH_ACCEL_STD_RAD_S2 = 4.0
"""Attitude filter: process noise, the roll and pitch angular acceleration (rad/s^2)."""
GATE_PROBABILITY = 0.9999
"""Attitude filter: the probability that a consistent sample passes the gate, per axis."""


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

    a_m: float = field(metadata=about("DH link length a (m)", 0.001, 1.0))
    d_m: float = field(metadata=about("DH offset d (m); must be 0 for joints 2 and 3", -1.0, 1.0))
    min_deg: float = field(metadata=about("lower travel limit of the mechanism (deg)", -180, 180))
    max_deg: float = field(metadata=about("upper travel limit of the mechanism (deg)", -180, 180))
    max_rpm: float = field(
        metadata=about("servo speed limit (rpm); an AX-12A turns 59 rpm unloaded at 12 V", 1, 59)
    )
    servo_id: int = field(metadata=about("Dynamixel id of the joint's servo", 0, 253))
    zero_tick: float = field(metadata=about("servo tick at joint angle 0 (512 = centre)", 0, 1023))
    sign: int = field(
        metadata=about("+1: the servo turns with the joint; -1: mounted reversed", choices=(-1, 1))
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
        metadata=about("parking pose: joint angles j1, j2, j3 (deg)", -180, 180),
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

    name: str = field(default="", metadata=about("a name for messages"))
    lo: Vec3 = field(default=(0.0, 0.0, 0.0), metadata=about("low corner x, y, z (m)", *_CORNER_M))
    hi: Vec3 = field(default=(0.0, 0.0, 0.0), metadata=about("high corner x, y, z (m)", *_CORNER_M))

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
        metadata=about("allowed boxes, [[region.allowed]] tables; at least one"),
    )
    keep_out: tuple[BoxConfig, ...] = field(
        default_factory=lambda: _boxes(default_region().keep_out),
        metadata=about("keep-out boxes, [[region.keep_out]] tables like the allowed boxes"),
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
        metadata=about("arm base in the body frame x, y, z (m)", -MOUNT_LIMIT_M, MOUNT_LIMIT_M),
    )
    rpy_deg: Vec3 = field(
        default=(0.0, 0.0, 0.0),
        metadata=about("arm base rotation in the body frame: roll, pitch, yaw (deg)", -180, 180),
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
        metadata=about("pymavlink connection (udpin:, udpout:, tcp:, tcpin:, DEVICE,BAUD)"),
    )
    sysid: int = field(
        default=0,
        metadata=about("system id; 0 = the autopilot's, once exactly one is heard", 0, 255),
    )
    compid: int = field(
        default=DEFAULT_COMPID,
        metadata=about(
            "component id (50 = MAV_COMP_ID_USER26, see docs/mavlink.md; not 1-6)", 7, 255
        ),
    )
    gripper_instance: int = field(
        default=1,
        metadata=about("MAV_CMD_DO_GRIPPER gripper number also obeyed (0 = none)", 0, 255),
    )
    heartbeat_hz: float = field(default=1.0, metadata=about("HEARTBEAT rate (Hz)", 0.5, 10))
    status_hz: float = field(default=10.0, metadata=about("status message rate (Hz)", 0.2, 100))
    statustext_max_hz: float = field(
        default=5.0,
        metadata=about("most STATUSTEXT a second; more are counted, not sent", 0.5, 50),
    )
    signing_key_file: str = field(
        default="", metadata=about("MAVLink 2 signing key file; empty = no signing")
    )
    signing_required: bool = field(
        default=False, metadata=about("refuse unsigned packets (needs signing_key_file)")
    )
    gripper_ack: str = field(
        default="final",
        metadata=about(
            "DO_GRIPPER answers: final = the result only (MAVSDK), progress = IN_PROGRESS first",
            choices=("final", "progress"),
        ),
    )
    param_encoding: str = field(
        default="auto",
        metadata=about(
            "integer parameters: auto = C-cast with ArduPilot, else bytewise",
            choices=("auto", "bytewise", "c_cast"),
        ),
    )


@dataclass(frozen=True, slots=True)
class BoardConfig:
    """The control board's UART."""

    url: str = field(default="/dev/ttyUSB0", metadata=about("serial device or pyserial URL"))
    baud: int = field(
        default=115200,
        metadata=about(
            "UART speed (bit/s); the board firmware's (115200 as shipped)", choices=BAUD_RATES
        ),
    )
    status_timeout_s: float = field(
        default=0.5, metadata=about("no board status for this long (s): link lost", 0.2, 5)
    )
    reconnect_min_s: float = field(
        default=0.5, metadata=about("first wait before reopening a lost port (s)", 0.1, 10)
    )
    reconnect_max_s: float = field(
        default=5.0, metadata=about("longest wait between reopen attempts (s)", 0.1, 10)
    )
    allow_firmware_without_info: bool = field(
        default=False,
        metadata=about(
            "run a board firmware older than 1.1.0 (no INFO): its servo ids and models unchecked"
        ),
    )


@dataclass(frozen=True, slots=True)
class ControlConfig:
    """The controller: attitude freshness, tilt, hold and arrival tolerances, target noise."""

    attitude_stale_s: float = field(
        default=0.5, metadata=about("attitude older than this (s) refuses level moves", 0.05, 1)
    )
    tilt_limit_deg: float = field(
        default=30.0, metadata=about("vehicle tilt above this (deg) refuses moves", 1, 60)
    )
    hold_rate_hz: float = field(
        default=20.0, metadata=about("re-solve rate while holding a point (Hz)", 5, 100)
    )
    move_tolerance_deg: float = field(
        default=2.0, metadata=about("arrived when every joint is this close (deg)", 0.5, 10)
    )
    phi_tie_deg: float = field(
        default_factory=lambda: _from_si(PHI_TIE_RAD, _ONE_DEG),
        metadata=about("ground angles this close (deg) tie; the shorter travel wins", 0, 45),
    )
    target_noise_m: float = field(
        default=TARGET_NOISE_M,
        metadata=about(
            "a streamed target's position noise, per axis (m): the camera's; what its track"
            " and a grab's judgement expect of each fix",
            0.001,
            0.1,
        ),
    )
    grab_waits_for_target: bool = field(
        default=False,
        metadata=about(
            "a GRAB with no streamed target waits for one and a goal on it (a capture"
            " mission) instead of switching the magnet at once"
        ),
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

    The defaults are the filter's documented SI values in degrees, to the last bit (so
    ``to_filter_config`` gives 0.015 rad, not 0.0149924); yaw keeps the filter's defaults.
    """

    angle_noise_deg: float = field(
        default=_from_si(ROLL_PITCH_STD_RAD, _ONE_DEG),
        metadata=about("roll/pitch measurement noise, vibration included (deg)", 0.01, 45),
    )
    rate_noise_deg_s: float = field(
        default=_from_si(RATE_STD_RAD_S, _ONE_DEG),
        metadata=about("angular rate measurement noise (deg/s)", 0.01, 1000),
    )
    accel_noise_deg_s2: float = field(
        default=_from_si(ROLL_PITCH_ACCEL_STD_RAD_S2, _ONE_DEG),
        metadata=about("process noise: roll/pitch angular acceleration (deg/s^2)", 0.1, 10000),
    )
    gate_sigma: float = field(
        default=_gate_sigma(GATE_PROBABILITY),
        metadata=about("refuse samples this many deviations off (sigma)", 1, 8),
    )

    def to_filter_config(self) -> AttitudeFilterConfig:
        """The filter's tuning in SI units; the gate as the probability that sigma bounds."""
        return AttitudeFilterConfig(
            roll_pitch_accel_std_rad_s2=math.radians(self.accel_noise_deg_s2),
            roll_pitch_std_rad=math.radians(self.angle_noise_deg),
            rate_std_rad_s=math.radians(self.rate_noise_deg_s),
            gate_probability=_gate_probability(self.gate_sigma),
        )


@dataclass(frozen=True, slots=True)
class LogConfig:
    """Recording and logging."""

    tlog_path: str = field(
        default="payload-ctrl.tlog", metadata=about("recording file (.tlog); empty = none")
    )
    flush_interval_s: float = field(
        default=0.5, metadata=about("the recording is flushed this often (s)", 0.01, 1)
    )
    verbosity: str = field(
        default="info",
        metadata=about("log level", choices=("debug", "info", "warning", "error")),
    )
    json_lines: bool = field(default=False, metadata=about("log as JSON lines, not text"))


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
        check_fields(self, "")
        check_whole(self)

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
