"""A token bucket over passed-in time: at most ``burst`` at once, ``rate_hz`` on average."""

from __future__ import annotations

from payload_ctrl.errors import ConfigError


class TokenBucket:
    """Allows events at ``rate_hz`` on average with bursts of up to ``burst``.

    Parameters
    ----------
    rate_hz
        Refill rate (tokens per second), > 0.
    burst
        Capacity (tokens), >= 1; the bucket starts full.
    """

    def __init__(self, rate_hz: float, burst: int) -> None:
        if not rate_hz > 0.0:
            raise ConfigError(f"rate must be > 0 Hz, got {rate_hz}")
        if burst < 1:
            raise ConfigError(f"burst must be >= 1, got {burst}")
        self.rate_hz = rate_hz
        self.burst = burst
        self._tokens = float(burst)
        self._last_s: float | None = None

    def _refill(self, now: float) -> None:
        if self._last_s is not None and now > self._last_s:
            self._tokens = min(
                float(self.burst), self._tokens + (now - self._last_s) * self.rate_hz
            )
        if self._last_s is None or now > self._last_s:
            self._last_s = now

    def take(self, now: float) -> bool:
        """Take one token at ``now`` (s); False (nothing taken) when the bucket is empty."""
        self._refill(now)
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        return False

    def available(self, now: float) -> int:
        """Whole tokens available at ``now`` (s), without taking any."""
        self._refill(now)
        return int(self._tokens)
