"""How far a filter's covariance can be believed: the innovations it saw, against what it expected.

A Kalman filter's covariance ``P`` is only as honest as its tuning: with the measurement noise
``R`` set for the worst camera (10 mm) and a 4 mm camera in front of it, ``P`` says the target is
known to about 10 mm when it is known to about 3. The normalised innovation squared of each update
(``NIS = y' S^-1 y``) has mean 1 per measured component when the tuning is right; scaling ``Q`` and
``R`` together by ``c`` leaves the gain unchanged and scales ``P`` by ``c``, so the mean NIS over
recent updates estimates the factor by which ``P`` is too small (> 1) or too large (< 1)
(Bar-Shalom, Li and Kirubarajan, *Estimation with Applications to Tracking and Navigation*, 2001,
sec. 5.4: the NIS test; the same statistic scales the covariance here).

The factor used is an upper confidence bound: the window's summed NIS divided by the lower
``confidence`` quantile of the chi-square of its degrees of freedom, so a short window (few
innovations, a loose estimate) scales ``P`` up, not down.
"""

from __future__ import annotations

import math
from collections import deque
from statistics import NormalDist

from payload_ctrl.errors import ConfigError

MIN_DOF = 6
"""Fewer measured components in the window than this: no evidence, the model's ``P`` as it is."""


def chi2_quantile_wh(probability: float, dof: int) -> float:
    """Quantile of the chi-square with ``dof`` degrees of freedom (Wilson-Hilferty, 1931).

    ``dof (1 - 2/(9 dof) + z sqrt(2/(9 dof)))^3`` with ``z`` the normal quantile: within 1 % of
    the exact value from 6 degrees of freedom on, for probabilities in [0.01, 0.99].

    Raises
    ------
    ConfigError
        ``probability`` not in (0, 1) or ``dof < 1``.
    """
    if not 0.0 < probability < 1.0 or dof < 1:
        raise ConfigError(f"chi-square quantile needs p in (0, 1) and dof >= 1, got {probability}")
    z = NormalDist().inv_cdf(probability)
    a = 2.0 / (9.0 * dof)
    return dof * max(0.0, 1.0 - a + z * math.sqrt(a)) ** 3


class InnovationWindow:
    """The NIS of a filter's last ``size`` accepted updates, and the covariance scale they imply.

    Parameters
    ----------
    size : int
        Updates kept (at 20 Hz, 40 is the last 2 s).
    confidence : float
        In (0, 1): the scale is an upper bound at this confidence.
    """

    __slots__ = ("_confidence", "_dof_sum", "_entries", "_scale")

    def __init__(self, size: int = 40, confidence: float = 0.95) -> None:
        if size < 1 or not 0.0 < confidence < 1.0:
            raise ConfigError(
                f"innovation window needs size >= 1 and confidence in (0, 1), got {size},"
                f" {confidence}"
            )
        self._confidence = confidence
        self._entries: deque[tuple[float, int]] = deque(maxlen=size)
        self._dof_sum = 0
        self._scale: float | None = 1.0
        """The scale of the window as it is; None: to be computed (it changed)."""

    def add(self, nis: float, dof: int) -> None:
        """One update's NIS (summed over its components) and its measured components."""
        if not (math.isfinite(nis) and nis >= 0.0) or dof < 1:
            return
        entries = self._entries
        if len(entries) == entries.maxlen:
            self._dof_sum -= entries[0][1]
        entries.append((nis, dof))
        self._dof_sum += dof
        self._scale = None

    def clear(self) -> None:
        """Forget every update (the filter restarted)."""
        self._entries.clear()
        self._dof_sum = 0
        self._scale = 1.0

    @property
    def dof(self) -> int:
        """Measured components in the window."""
        return self._dof_sum

    def scale(self) -> float:
        """The factor (> 0) to multiply the filter's covariance by: 1 with too little evidence."""
        scale = self._scale
        if scale is None:
            dof = self._dof_sum
            if dof < MIN_DOF:
                scale = 1.0
            else:
                total = sum(nis for nis, _ in self._entries)
                low = chi2_quantile_wh(1.0 - self._confidence, dof)
                scale = max(total, 1e-12) / max(low, 1e-12)
            self._scale = scale
        return scale
