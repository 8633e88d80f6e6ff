"""What the MAVLink component is set up with and counts, and what its ``step`` exchanges.

:class:`ComponentConfig` (identity, rates in Hz, times in s), :class:`ComponentCounters` (what it
refused, ignored or dropped), and the input and output types of
:meth:`payload_ctrl.mavlink.component.MavlinkComponent.step`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from payload_ctrl.core.events import (
    MagnetRequest,
    MoveRequest,
    ParkRequest,
    RequestUpdate,
    StatusText,
    StopRequest,
    TargetRefused,
    TargetUpdate,
    Tick,
    VehiclePosition,
)
from payload_ctrl.errors import ConfigError
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.mavlink.messages import MavlinkIn, MavlinkOut, SysidChanged
from payload_ctrl.mavlink.metadata import ComponentMetadata
from payload_ctrl.mavlink.status import ArmStatusSnapshot

GRIPPER_ACK_STYLES = ("final", "progress")
"""``ComponentConfig.gripper_ack``: DO_GRIPPER answered with the final result only, or with
IN_PROGRESS first (see docs/mavlink.md: MAVSDK's Gripper plugin fails on IN_PROGRESS)."""
PARAM_ENCODINGS = ("auto", "bytewise", "c_cast")
"""``ComponentConfig.param_encoding``: follow the vehicle's autopilot, or fixed."""
MIN_STREAM_PERIOD_S = 0.01
"""Fastest status or mirror period MAV_CMD_SET_MESSAGE_INTERVAL may set (100 Hz)."""
MAX_STREAM_PERIOD_S = 5.0
"""Slowest status or mirror period it may set (0.2 Hz): slower is "off", which is -1."""


CoreRequest = MoveRequest | ParkRequest | StopRequest | MagnetRequest
"""Requests the component hands to the core."""

ComponentInput = (
    AttitudeSample
    | VehiclePosition
    | MavlinkIn
    | RequestUpdate
    | StatusText
    | TargetRefused
    | ArmStatusSnapshot
    | Tick
)
"""What :meth:`MavlinkComponent.step` accepts."""

ComponentOutput = (
    MavlinkOut | CoreRequest | TargetUpdate | AttitudeSample | VehiclePosition | SysidChanged
)
"""What it returns: MAVLink messages to encode, events for the core, and identity changes."""


@dataclass(frozen=True, slots=True, kw_only=True)
class ComponentConfig:
    """Identity, rates and timeouts of the MAVLink component (times in s, rates in Hz).

    What the configuration's ``[mavlink]`` sets has no default here (``app/wiring.py``).

    Attributes
    ----------
    sysid
        System id used until (or instead of) latching the autopilot's.
    latch_sysid
        Latch the autopilot's system id when exactly one autopilot is heard.
    latch_window_s
        How long after the first autopilot heartbeat to listen for others before latching.
    compid
        Our component id.
    gripper_instance
        The MAV_CMD_DO_GRIPPER gripper id we answer besides our compid and 0 (None: none).
    heartbeat_period_s
        HEARTBEAT period.
    status_rate_hz
        PAYLOAD_ARM_STATUS rate (0: only on request).
    mirror_rate_hz
        Rate of the standard mirror (NAMED_VALUE_INT/FLOAT, DEBUG_VECT; 0: only on request).
    statustext_rate_hz, statustext_burst
        STATUSTEXT limit (average rate and burst); suppressed texts are counted and reported.
        ERROR and more severe texts have a budget of their own, as large: warnings cannot use
        it up. Streamed-target refusals are digested (``TargetRefusalDigest``): per reason, the
        first of a run, then one count every 2 s.
    in_progress_period_s
        How often a running command's IN_PROGRESS is repeated (keeps clients from retrying).
    request_timeout_s
        A running command with no word from the core for this long is failed.
    retry_memory_s
        How long a finished command is remembered to answer retries without running it again.
    control_timeout_s
        Control lapses when nothing was heard from the controller for this long.
    param_rate_hz, param_burst
        PARAM_VALUE pace while streaming the list (serial links are slow).
    signing_required
        Reported in the status flags (the codec enforces it).
    vehicle_streams
        ``(message id, rate Hz)`` pairs asked of our autopilot with MAV_CMD_SET_MESSAGE_INTERVAL
        once it is known (default ATTITUDE 50 Hz, LOCAL_POSITION_NED 10 Hz; empty: ask nothing).
    stream_request_timeout_s, stream_request_tries
        Wait for the autopilot's COMMAND_ACK, and how often to send each request.
    gripper_ack
        ``"final"``: MAV_CMD_DO_GRIPPER gets only its final answer (MAVSDK's Gripper takes the
        first ACK as the result and crashes on the next); ``"progress"``: IN_PROGRESS first.
    param_encoding
        Integer parameters in PARAM_VALUE / PARAM_SET: ``"auto"`` C-cast when our system's
        autopilot is ArduPilot, else bytewise; or ``"bytewise"`` / ``"c_cast"`` always.
    metadata
        The component metadata files served by MAVLink FTP and named by COMPONENT_METADATA
        (:mod:`payload_ctrl.mavlink.metadata`); None serves an empty tree and denies
        COMPONENT_METADATA.
    """

    sysid: int
    latch_sysid: bool
    latch_window_s: float = 2.0
    compid: int
    gripper_instance: int | None
    heartbeat_period_s: float
    status_rate_hz: float
    mirror_rate_hz: float = 2.0
    statustext_rate_hz: float
    statustext_burst: int = 5
    in_progress_period_s: float = 0.5
    request_timeout_s: float = 60.0
    retry_memory_s: float = 10.0
    control_timeout_s: float = 10.0
    param_rate_hz: float = 200.0
    param_burst: int = 20
    signing_required: bool
    vehicle_streams: tuple[tuple[int, float], ...] = ((30, 50.0), (32, 10.0))
    stream_request_timeout_s: float = 1.0
    stream_request_tries: int = 3
    gripper_ack: str
    param_encoding: str
    metadata: ComponentMetadata | None

    def __post_init__(self) -> None:
        if self.gripper_ack not in GRIPPER_ACK_STYLES:
            raise ConfigError(f"gripper_ack must be one of {GRIPPER_ACK_STYLES}")
        if self.param_encoding not in PARAM_ENCODINGS:
            raise ConfigError(f"param_encoding must be one of {PARAM_ENCODINGS}")
        for name in ("sysid", "compid"):
            value = getattr(self, name)
            if not 1 <= value <= 255:
                raise ConfigError(f"{name} must be 1-255, got {value}")
        if self.gripper_instance is not None and not 1 <= self.gripper_instance <= 255:
            raise ConfigError(f"gripper_instance must be 1-255, got {self.gripper_instance}")
        for name in (
            "latch_window_s",
            "heartbeat_period_s",
            "in_progress_period_s",
            "request_timeout_s",
            "retry_memory_s",
            "control_timeout_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"{name} must be a positive number of seconds, got {value}")
        for name in ("status_rate_hz", "mirror_rate_hz"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"{name} must be >= 0 Hz, got {value}")


@dataclass(slots=True)
class ComponentCounters:
    """What the component refused, ignored or dropped (nothing is dropped silently)."""

    commands: int = 0
    retries_answered: int = 0
    not_for_us: int = 0
    """Packets addressed to another system or component (commands, ACKs, targets, params)."""
    broadcasts_left: int = 0
    """Broadcast commands left to the autopilot (unknown to us, or naming another gripper or
    another message's interval)."""
    unsupported: int = 0
    denied: int = 0
    not_in_control: int = 0
    targets: int = 0
    targets_refused: int = 0
    own_refusals: int = 0
    unmatched_updates: int = 0
    timed_out: int = 0
    echoes: int = 0
    """Packets with our own sysid and compid (our own, come back through a router or a loop)."""
    link_drops: int = 0
    """Packets the codec dropped (:class:`LinkDrop`: garbage, bad CRC, signing refusals...)."""
    statustext_suppressed: int = 0
