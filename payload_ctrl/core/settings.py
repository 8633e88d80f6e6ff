"""What the controller core needs to know: the arm, its region and mount, gates, rates, timeouts."""

from __future__ import annotations

import math
from dataclasses import dataclass

from payload_ctrl.errors import ConfigError
from payload_ctrl.estimation.attitude import AttitudeFilterConfig
from payload_ctrl.estimation.target_track import TargetTrackConfig
from payload_ctrl.kinematics import ArmModel, Mount, WorkRegion


@dataclass(frozen=True, slots=True, kw_only=True)
class ControllerSettings:
    """Settings of the core (SI units).

    What the configuration sets has no default here (``app/wiring.py`` passes it from the
    configuration, docs/configuration.md); the rest are this project's decisions.
    """

    arm: ArmModel
    region: WorkRegion
    mount: Mount
    attitude_stale_s: float
    """An attitude older than this refuses level/NED targets and freezes a hold."""
    position_stale_s: float = 0.5
    """A LOCAL_POSITION_NED older than this refuses NED targets."""
    tilt_limit_rad: float
    """Vehicle tilt (angle of its down axis from gravity) beyond which no motion starts."""
    hold_rate_hz: float
    """How often a hold or an intercept is re-solved."""
    move_tolerance_rad: float
    """A move is done when every measured joint is this close to its goal and none is moving."""
    board_timeout_s: float
    """No board status for this long: the board is lost (FAULT), nothing new is sent."""
    baud: int
    """Board UART baud rate (8N1), for pacing commands."""
    command_frame_bytes: int = 19
    """Bytes of one arm-command frame on the wire (see docs/board-protocol.md)."""
    actuation_delay_s: float = 0.03
    """From a command leaving to the servos acting on it (wire, board loop, servo response)."""
    move_timeout_margin_s: float = 1.5
    """A move fails when not done by 1.5 x its travel time plus this."""
    magnet_timeout_s: float = 2.5
    """A magnet change (about 1 s) fails when the board does not report it done by then."""
    magnet_budget_wait_s: float = 14.0
    """Longest the board may hold a magnet action for the EPM's duty limiter (s): a release
    from a nearly spent budget waits (12000 + 360) units at 900 a second (board-protocol.md)."""
    target_timeout_s: float = 1.0
    """A streamed target not updated for this long ends the intercept."""
    resend_after_s: float = 0.15
    """A command the board's STATUS does not show taken (``last_seq``) this long after it went
    out is re-sent, with the same seq, while the request that wanted it is live."""
    max_resends: int = 3
    """Re-sends of one command before the core gives up on it (the request then times out)."""
    phi_tie_rad: float
    """Ground angles this close tie in the choice of a solution (the shorter travel wins)."""
    grab_waits_for_target: bool
    """A GRAB with no intercept in progress waits, as one in an intercept does, for a streamed
    target and a goal on it (``GRAB_ON_TARGET_WAIT_S``), instead of switching the magnet at
    once: a capture mission's DO_GRIPPER before the camera has seen the object."""
    allow_firmware_without_info: bool
    """Run a board firmware that reports no INFO (older than 1.1.0), its servos unchecked."""
    attitude_filter: AttitudeFilterConfig
    """The attitude filter's tuning."""
    target_track: TargetTrackConfig
    """The target track's tuning (its fix noise also judges a grab: ``core.contact``)."""

    def __post_init__(self) -> None:
        positive = (
            "attitude_stale_s",
            "position_stale_s",
            "tilt_limit_rad",
            "hold_rate_hz",
            "move_tolerance_rad",
            "board_timeout_s",
            "move_timeout_margin_s",
            "magnet_timeout_s",
            "magnet_budget_wait_s",
            "target_timeout_s",
            "resend_after_s",
        )
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"{name}: must be a finite number > 0, got {value!r}")
        if not 0.0 <= self.actuation_delay_s < 1.0:
            raise ConfigError("actuation_delay_s: must be within [0, 1) s")
        if not 0 <= self.max_resends <= 100:
            raise ConfigError(f"max_resends: must be within 0..100, got {self.max_resends!r}")
        if self.baud <= 0 or self.command_frame_bytes <= 0:
            raise ConfigError("baud and command_frame_bytes: must be positive")
