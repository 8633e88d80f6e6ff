"""The vehicle clock seen from the companion: offset estimate, drift allowance, reboot detection.

Every attitude sample pairs the companion's arrival time ``now`` with the vehicle's ``time_boot_s``.
Their difference ``now - time_boot_s`` is the clock offset plus the transport delay, and the delay
is never negative, so the smallest difference seen is the best offset estimate (plus the link's
minimum latency, which can be configured). Clocks drift (crystals: tens of ppm), so the estimate
creeps up at ``drift_allowance`` seconds per second and any lower difference replaces it at once.
A vehicle reboot restarts ``time_boot_s``: a step back by more than ``reset_jump_s``, or
``late_samples_to_reset`` samples in a row later than the estimate by more than ``reset_jump_s``
(the reboot hidden in a long link outage), re-anchors the estimate and is reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from payload_ctrl.errors import ConfigError


class ClockEvent(Enum):
    """What one ``(now, time_boot_s)`` pair did to the clock estimate."""

    FIRST = "first"
    """The first pair: the estimate starts from it."""
    TRACKING = "tracking"
    """The pair is consistent with the estimate (and may have lowered it)."""
    LATE = "late"
    """Later than the estimate by more than ``reset_jump_s``: a delayed message (ignored)."""
    RESET = "reset"
    """The vehicle clock restarted (reboot) or jumped: the estimate was re-anchored."""
    REJECTED = "rejected"
    """A time is not finite: ignored and counted."""


@dataclass(frozen=True, slots=True)
class VehicleClockConfig:
    """Tuning of the offset estimate (s, s/s)."""

    drift_allowance: float = 2e-4
    """How fast (s per s) the estimate may creep up between low-latency samples: 200 ppm covers
    two crystal clocks' drift and lets a raised link latency floor in within seconds."""
    reset_jump_s: float = 1.0
    """A vehicle time step back by more than this is a reboot."""
    late_samples_to_reset: int = 20
    """This many samples in a row later than the estimate by more than ``reset_jump_s``
    re-anchor it."""
    min_latency_s: float = 0.0
    """Known minimum transport latency (s), removed from the offset."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.drift_allowance) and 0.0 <= self.drift_allowance < 0.1):
            raise ConfigError(f"drift_allowance must be in [0, 0.1), got {self.drift_allowance!r}")
        if not (math.isfinite(self.reset_jump_s) and self.reset_jump_s > 0.0):
            raise ConfigError(f"reset_jump_s must be finite and > 0, got {self.reset_jump_s!r}")
        if self.late_samples_to_reset < 1:
            raise ConfigError(
                f"late_samples_to_reset must be >= 1, got {self.late_samples_to_reset!r}"
            )
        if not (math.isfinite(self.min_latency_s) and self.min_latency_s >= 0.0):
            raise ConfigError(f"min_latency_s must be finite and >= 0, got {self.min_latency_s!r}")


@dataclass(frozen=True, slots=True)
class ClockCounters:
    """What the clock estimate has seen."""

    observed: int
    late: int
    resets: int
    rejected: int


class VehicleClock:
    """Maps companion time (``now``, s) to the vehicle's ``time_boot_s`` (s) and back.

    Examples
    --------
    >>> clock = VehicleClock()
    >>> clock.observe(now=100.020, time_boot_s=5.000)
    <ClockEvent.FIRST: 'first'>
    >>> clock.observe(now=100.031, time_boot_s=5.020)  # this one came faster
    <ClockEvent.TRACKING: 'tracking'>
    >>> round(clock.to_vehicle(100.5), 3)
    5.489
    """

    __slots__ = (
        "_config",
        "_last_now",
        "_last_time_boot",
        "_late",
        "_late_min",
        "_late_run",
        "_observed",
        "_offset",
        "_rejected",
        "_resets",
    )

    def __init__(self, config: VehicleClockConfig | None = None) -> None:
        self._config = config if config is not None else VehicleClockConfig()
        self._offset: float | None = None
        self._last_now = 0.0
        self._last_time_boot = 0.0
        self._late_run = 0
        self._late_min = math.inf
        self._observed = self._late = self._resets = self._rejected = 0

    @property
    def offset_s(self) -> float | None:
        """``now - time_boot_s`` for a message with no transport delay; None before the first."""
        if self._offset is None:
            return None
        return self._offset - self._config.min_latency_s

    def counters(self) -> ClockCounters:
        """Pairs observed, late ones, resets, rejected ones."""
        return ClockCounters(self._observed, self._late, self._resets, self._rejected)

    def observe(self, now: float, time_boot_s: float) -> ClockEvent:
        """Take one pair: the companion time ``now`` (s) a message arrived, its ``time_boot_s``.

        ``time_boot_s`` is the message's own timestamp (not minus an estimator delay: that is
        how old the data is, not when the message was stamped).
        """
        if not (math.isfinite(now) and math.isfinite(time_boot_s)):
            self._rejected += 1
            return ClockEvent.REJECTED
        self._observed += 1
        difference = now - time_boot_s
        cfg = self._config
        if self._offset is None:
            self._anchor(now, time_boot_s, difference)
            return ClockEvent.FIRST
        if time_boot_s < self._last_time_boot - cfg.reset_jump_s:
            self._resets += 1
            self._anchor(now, time_boot_s, difference)
            return ClockEvent.RESET
        allowed = self._offset + cfg.drift_allowance * max(0.0, now - self._last_now)
        self._last_now = now
        self._last_time_boot = max(self._last_time_boot, time_boot_s)
        if difference > allowed + cfg.reset_jump_s:
            self._offset = allowed
            self._late += 1
            self._late_run += 1
            self._late_min = min(self._late_min, difference)
            if self._late_run >= cfg.late_samples_to_reset:
                self._resets += 1
                self._anchor(now, time_boot_s, self._late_min)
                return ClockEvent.RESET
            return ClockEvent.LATE
        self._late_run = 0
        self._late_min = math.inf
        self._offset = min(allowed, difference)
        return ClockEvent.TRACKING

    def _anchor(self, now: float, time_boot_s: float, offset: float) -> None:
        self._offset = offset
        self._last_now = now
        self._last_time_boot = time_boot_s
        self._late_run = 0
        self._late_min = math.inf

    def to_vehicle(self, now: float) -> float | None:
        """The vehicle time (s) at companion time ``now`` (s); None before the first pair."""
        offset = self.offset_s
        return None if offset is None else now - offset

    def to_companion(self, time_boot_s: float) -> float | None:
        """The companion time (s) at vehicle time ``time_boot_s``; None before the first pair."""
        offset = self.offset_s
        return None if offset is None else time_boot_s + offset
