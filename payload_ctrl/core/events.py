"""The core's vocabulary: events in, outputs out.

Adapters at the edges (MAVLink, board UART, timers, log replay) turn bytes into these frozen
dataclasses and back; the core sees nothing else. Times are seconds: ``now`` is the companion's
monotonic clock; ``time_boot_s`` is the vehicle's own clock (MAVLink ``time_boot_ms`` / 1000).
Angles are radians, lengths metres. ``AttitudeSample`` is the estimators' own
(``payload_ctrl.estimation.samples``), below the core.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, Flag, IntEnum, auto

from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.vectors import NAN3, Vec3


class TargetFrame(Enum):
    """Frames a target can be given in (all relative to the arm base except LOCAL_NED)."""

    BODY_FRD = "body"
    """Arm base frame axes (X forward, Y right, Z down), fixed to the vehicle body."""
    LEVEL = "level"
    """Gravity- and heading-aligned, origin at the arm base (rotated by roll and pitch)."""
    LOCAL_NED = "local_ned"
    """The autopilot's local NED frame: a point on the ground; needs the vehicle's position."""


class MagnetAction(IntEnum):
    """What to do with the magnet: on a MoveRequest, after arrival.

    The values are MAV_CMD_PAYLOAD_MOVE / HOLD param 2 (the dialect's PAYLOAD_MAGNET_ACTION),
    chosen so that no number means release here and hold or keep in MAV_CMD_DO_GRIPPER's
    GRIPPER_ACTIONS (0 release, 1 grab, 2 hold): 0 is keep (an unset parameter never drops a
    load), 1 grab as there, release 3 (undefined there); 2 is refused.
    """

    KEEP = 0
    GRAB = 1
    RELEASE = 3


class MagnetState(IntEnum):
    """The magnet as the board reports it (never as it was asked)."""

    OFF = 0
    MAGNETISING = 1
    ON = 2
    DEMAGNETISING = 3
    UNKNOWN = 4


NO_SEQ = 0xFFFF
"""``BoardStatus.last_seq`` of a board that has taken no command since it booted, and the
board protocol's sequence number of a refusal whose frame could not be read: never a command's
own sequence number (those run 0..0xFFFE)."""


class BoardFlags(Flag):
    """What the board's STATUS says of itself, in the core's terms (the board adapter maps its
    wire bits to these; the values are not the wire's)."""

    NONE = 0
    LIMIT_REFUSED = auto()
    """The board's travel-limit check refused the last command (cleared by the next one taken)."""
    SERVO_TIMEOUT = auto()
    """At least one servo was not read in the poll the board shows (its joint is NaN)."""
    PARKING = auto()
    """The boot park is running; the board refuses commands until it ends."""
    SERVO_ERROR = auto()
    """At least one servo reported Dynamixel error bits."""
    BROWNOUT_RESET = auto()
    """The board's last reset was a brown-out (supply dip), not a power-on."""
    MAGNET_PENDING = auto()
    """A magnet action waits on the board: for the arm to arrive, or for the magnet's duty
    budget."""
    SERVO_SHUTDOWN = auto()
    """A servo's alarm Shutdown stopped it: no torque until its power is cycled."""
    TX_OVERFLOW = auto()
    """The board dropped a frame it had to send since its last STATUS."""


class ArmState(IntEnum):
    """Arm state machine, driven by the board's status."""

    BOOTING = 0
    PARKED = 1
    IDLE = 2
    MOVING = 3
    HOLDING = 4
    FAULT = 5


class RequestState(Enum):
    """Progress of a request, reported by the core through ``RequestUpdate``."""

    IN_PROGRESS = "in_progress"
    DONE = "done"
    FAILED = "failed"
    REFUSED = "refused"
    BUSY = "busy"
    """Refused for now: a conflicting action is running (COMMAND_ACK TEMPORARILY_REJECTED)."""


class Refusal(IntEnum):
    """Why a request or target was refused (also the dialect's PAYLOAD_REFUSAL enum values)."""

    NONE = 0
    NOT_FINITE = 1
    OUT_OF_RANGE = 2
    UNKNOWN_FRAME = 3
    OUT_OF_REACH = 4
    JOINT_LIMIT = 5
    WORK_REGION = 6
    STALE_ATTITUDE = 7
    TILT_LIMIT = 8
    NO_POSITION = 9
    BOARD_FAULT = 10
    BOARD_REFUSED = 11
    NOT_IN_CONTROL = 12
    BUSY = 13
    TIMEOUT = 14
    MISSED = 15


# ---------------------------------------------------------------- inputs from the vehicle


@dataclass(frozen=True, slots=True)
class VehiclePosition:
    """LOCAL_POSITION_NED: position (m) and velocity (m/s) in the local NED frame."""

    time_boot_s: float
    position_ned_m: Vec3
    velocity_ned_m_s: Vec3


# ---------------------------------------------------------------- requests from users


@dataclass(frozen=True, slots=True)
class Requester:
    """Who sent a request: MAVLink system and component id (0, 0 for local callers)."""

    sysid: int
    compid: int


@dataclass(frozen=True, slots=True)
class MoveRequest:
    """Move the magnet to ``target`` (m) in ``frame``, then apply ``magnet``.

    ``hold``: keep the point fixed in the level frame against the vehicle's sway after arrival.
    """

    request_id: int
    requester: Requester
    frame: TargetFrame
    target: Vec3
    magnet: MagnetAction = MagnetAction.KEEP
    hold: bool = False


@dataclass(frozen=True, slots=True)
class TargetUpdate:
    """A streamed target (e.g. a vision node at 10-50 Hz): track it and intercept/hold it.

    ``velocity`` (m/s, same frame) is NaN when unknown; ``time_boot_s`` is the vehicle clock.
    """

    requester: Requester
    frame: TargetFrame
    target: Vec3
    time_boot_s: float
    velocity: Vec3 = NAN3


@dataclass(frozen=True, slots=True)
class MagnetRequest:
    """Grab (magnetise) or release (demagnetise) without moving; HOLD-style KEEP is a no-op."""

    request_id: int
    requester: Requester
    action: MagnetAction


@dataclass(frozen=True, slots=True)
class ParkRequest:
    """Move to the parking pose (the magnet is left as it is)."""

    request_id: int
    requester: Requester


@dataclass(frozen=True, slots=True)
class StopRequest:
    """Stop where the arm is now: end any move, hold or intercept (the magnet is left as it is)."""

    request_id: int
    requester: Requester


@dataclass(frozen=True, slots=True)
class ControlRequest:
    """Take (``take=True``) or release control of the arm for ``requester``."""

    request_id: int
    requester: Requester
    take: bool


# ---------------------------------------------------------------- from the board and timers


@dataclass(frozen=True, slots=True)
class BoardStatus:
    """The board's status report, in joint terms (rad); see docs/board-protocol.md.

    A joint is NaN when its servo did not answer the board's last poll (the core calls that a
    fault). ``load`` is a signed fraction of the maximum torque (-1..1); ``flags`` are what the
    board says of itself (``BoardFlags``).
    """

    joints_rad: Vec3
    moving: tuple[bool, bool, bool]
    magnet: MagnetState
    servo_errors: tuple[int, int, int]
    last_seq: int
    boot_count: int
    flags: BoardFlags
    load: tuple[float, float, float] = (0.0, 0.0, 0.0)
    temperature_c: tuple[float, float, float] = (0.0, 0.0, 0.0)
    voltage_v: float = float("nan")


@dataclass(frozen=True, slots=True)
class BoardIdentity:
    """What the board says it is (its INFO frame), once per connection.

    ``firmware`` is (major, minor, patch), or None for a firmware that reports no identity (older
    than 1.1.0: it refused the request); then the other fields are empty. ``servo_models`` are
    the servos' Model Numbers (12 = AX-12A; 0 = not read yet), ``stray_id`` a Dynamixel id the
    board does not drive at which a servo answered its bus scan (a servo with a wrong id).
    """

    firmware: tuple[int, int, int] | None
    build_id: int = 0
    servo_ids: tuple[int, int, int] = (0, 0, 0)
    servo_models: tuple[int, int, int] = (0, 0, 0)
    stray_id: int | None = None


@dataclass(frozen=True, slots=True)
class BoardRefusal:
    """The board refused command ``seq`` for ``reason`` (a board-protocol reason code)."""

    seq: int
    reason: int


@dataclass(frozen=True, slots=True)
class Tick:
    """Timer: lets the core run its periodic work (hold re-solve, timeouts, status)."""


InputEvent = (
    AttitudeSample
    | VehiclePosition
    | MoveRequest
    | TargetUpdate
    | MagnetRequest
    | ParkRequest
    | StopRequest
    | ControlRequest
    | BoardStatus
    | BoardRefusal
    | BoardIdentity
    | Tick
)


# ---------------------------------------------------------------- outputs


@dataclass(frozen=True, slots=True)
class RequestUpdate:
    """Progress or outcome of request ``request_id`` (0..100 %, NaN when unknown)."""

    request_id: int
    state: RequestState
    refusal: Refusal = Refusal.NONE
    text: str = ""
    progress_pct: float = float("nan")


@dataclass(frozen=True, slots=True)
class BoardCommandOut:
    """Send an arm command to the board: joint goals (rad), speeds (rad/s), magnet action.

    The board applies an arm command's magnet action only on arrival, and a newer arm command
    cancels it; the core therefore sends magnet actions as ``MagnetCommandOut`` and KEEP here.
    """

    seq: int
    joints_rad: Vec3
    speeds_rad_s: Vec3
    magnet: MagnetAction


@dataclass(frozen=True, slots=True)
class MagnetCommandOut:
    """Send a magnet action to the board, applied at once (the board's MAGNET frame)."""

    seq: int
    action: MagnetAction


class Severity(IntEnum):
    """How much a ``StatusText`` matters: the syslog severities (RFC 5424), which MAV_SEVERITY
    takes over value for value."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


@dataclass(frozen=True, slots=True)
class StatusText:
    """An event for people (MAVLink STATUSTEXT): severity a ``Severity``."""

    severity: Severity
    text: str


@dataclass(frozen=True, slots=True)
class TargetRefused:
    """A streamed target was refused (counted in the status)."""

    refusal: Refusal
    text: str


OutputEvent = RequestUpdate | BoardCommandOut | MagnetCommandOut | StatusText | TargetRefused
