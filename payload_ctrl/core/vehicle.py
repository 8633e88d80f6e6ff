"""What the core knows of the vehicle: its filtered attitude (on the companion's clock through
``VehicleClock``) and its LOCAL_NED position, and targets taken into the arm frame with them."""

from __future__ import annotations

import math

from payload_ctrl.core.decision import tilt_refusal
from payload_ctrl.core.events import (
    OutputEvent,
    Refusal,
    Severity,
    StatusText,
    TargetFrame,
    VehiclePosition,
)
from payload_ctrl.core.odometry import EstimateOffset
from payload_ctrl.core.refusals import RefusedError
from payload_ctrl.core.settings import ControllerSettings
from payload_ctrl.core.targets import level_target_to_arm, ned_target_to_arm
from payload_ctrl.estimation.attitude import AttitudeEstimate, AttitudeFilter
from payload_ctrl.estimation.clock import VehicleClock
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.kinematics import gravity_in_arm
from payload_ctrl.kinematics.frames import LEVEL_GRAVITY
from payload_ctrl.vectors import Vec3

LANDING_DESCENT_M_S = 0.3
"""A vehicle sinking at least this fast (m/s down, LOCAL_POSITION_NED vz) descends: below the
landing speeds of ArduPilot Copter (LAND_SPEED, 0.5 m/s) and PX4 (MPC_LAND_SPEED, 0.7 m/s),
above a hover's vertical wander. An idle arm with the magnet off parks then
(``Controller``, docs/missions.md)."""


class VehicleState:
    """The vehicle's attitude and position as the core last took them (times in s, companion)."""

    def __init__(self, settings: ControllerSettings) -> None:
        self.settings = settings
        self.filter = AttitudeFilter(settings.attitude_filter)
        self.clock = VehicleClock()
        self.attitude_arrival_s = -math.inf
        self.position: VehiclePosition | None = None
        self.position_arrival_s = -math.inf
        self.wander = EstimateOffset()
        """The position estimate's wander from the vehicle's own motion (``core.odometry``)."""

    def reconfigure(self, settings: ControllerSettings) -> None:
        """Take new settings; the filter keeps its estimate, retuned when its tuning changed."""
        self.settings = settings
        if settings.attitude_filter != self.filter.config:
            self.filter.retune(settings.attitude_filter)

    def on_attitude(self, now: float, sample: AttitudeSample, out: list[OutputEvent]) -> None:
        verdict = self.filter.update(sample)
        if verdict.accepted:
            self.clock.observe(now, sample.time_boot_s)
            self.attitude_arrival_s = now
            if verdict.reset is not None and verdict.reset.value != "first_sample":
                out.append(
                    StatusText(Severity.NOTICE, f"attitude filter restarted: {verdict.reset.value}")
                )

    def on_position(self, now: float, position: VehiclePosition, out: list[OutputEvent]) -> None:
        values = (*position.position_ned_m, position.time_boot_s)
        if all(math.isfinite(v) for v in values):
            self.position = position
            self.position_arrival_s = now
            # carried over no longer than a position stays fresh
            self.wander.on_position(position, self.settings.position_stale_s)

    def descending(self, now: float) -> bool:
        """Whether a fresh position says the vehicle sinks at ``LANDING_DESCENT_M_S`` or more."""
        p = self.position
        return (
            p is not None
            and self.position_fresh(now)
            and p.velocity_ned_m_s[2] >= LANDING_DESCENT_M_S
        )

    def position_fresh(self, now: float) -> bool:
        """Whether a position came within ``position_stale_s`` of ``now``."""
        return now - self.position_arrival_s <= self.settings.position_stale_s

    def attitude_now(self, now: float, ahead_s: float = 0.0) -> AttitudeEstimate | None:
        """The filtered attitude predicted to ``now + ahead_s``; None when stale or absent."""
        if now - self.attitude_arrival_s > self.settings.attitude_stale_s:
            return None
        t_vehicle = self.clock.to_vehicle(now + ahead_s)
        if t_vehicle is None:
            return None
        return self.filter.estimate_at(t_vehicle)

    def to_arm(self, now: float, frame: TargetFrame, target: Vec3) -> tuple[Vec3, Vec3]:
        """A request's target in the arm frame and gravity there, both for when the arm will
        act; refused on tilt, or for a level or LOCAL_NED target without a fresh attitude."""
        s = self.settings
        estimate = self.attitude_now(now, s.actuation_delay_s)
        tilted = None if estimate is None else tilt_refusal(estimate.tilt_rad, s.tilt_limit_rad)
        if tilted is not None:
            raise RefusedError(Refusal.TILT_LIMIT, tilted)
        if frame is TargetFrame.BODY_FRD:
            gravity = (
                LEVEL_GRAVITY
                if estimate is None
                else gravity_in_arm(estimate.roll, estimate.pitch, s.mount)
            )
            return target, gravity
        if estimate is None:
            raise RefusedError(Refusal.STALE_ATTITUDE, "attitude stale or missing")
        return self.to_arm_with(estimate, now, frame, target)

    def to_arm_with(
        self,
        estimate: AttitudeEstimate,
        now: float,
        frame: TargetFrame,
        point: Vec3,
        later_s: float = 0.0,
    ) -> tuple[Vec3, Vec3]:
        """A LEVEL or LOCAL_NED point in the arm frame, and gravity there, for ``estimate``.

        For LOCAL_NED the vehicle's position is dead-reckoned to when the arm acts, plus
        ``later_s`` (s).
        """
        s = self.settings
        gravity = gravity_in_arm(estimate.roll, estimate.pitch, s.mount)
        if frame is TargetFrame.LEVEL:
            return level_target_to_arm(point, estimate.roll, estimate.pitch, s.mount), gravity
        position = self.position
        if position is None or now - self.position_arrival_s > s.position_stale_s:
            raise RefusedError(Refusal.NO_POSITION, "LOCAL_POSITION_NED stale or missing")
        vehicle = position.position_ned_m
        if all(math.isfinite(v) for v in position.velocity_ned_m_s):
            # Dead-reckon the vehicle to when the arm acts.
            dt = max(0.0, now - self.position_arrival_s) + s.actuation_delay_s + later_s
            v = position.velocity_ned_m_s
            vehicle = (vehicle[0] + v[0] * dt, vehicle[1] + v[1] * dt, vehicle[2] + v[2] * dt)
        arm_target = ned_target_to_arm(
            point, vehicle, estimate.roll, estimate.pitch, estimate.yaw, s.mount
        )
        return arm_target, gravity
