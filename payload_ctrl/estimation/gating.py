"""What happened to a sample, and the rules that decide it: time order, gaps, the Mahalanobis gate.

Shared by the attitude filter and the target tracker. A sample is either accepted (perhaps with a
re-initialisation of the filter, and why) or dropped with a reason; every outcome is counted.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from statistics import NormalDist
from types import MappingProxyType

from payload_ctrl.errors import ConfigError


class DropReason(Enum):
    """Why a sample was not used."""

    NOT_FINITE = "not_finite"
    """A time, angle, position or delay is NaN or infinite (a NaN rate only means "not sent")."""
    OUT_OF_RANGE = "out_of_range"
    """An angle outside its range (roll and yaw beyond +-2 pi, pitch beyond +-pi/2), a negative
    delay or a negative time."""
    DUPLICATE = "duplicate"
    """Same effective time as the last accepted sample (e.g. two messages of one estimate)."""
    OUT_OF_ORDER = "out_of_order"
    """Older than the last accepted sample (reordered on the link, or from a slower source)."""
    OUTLIER = "outlier"
    """Innovation outside the Mahalanobis gate."""


class ResetReason(Enum):
    """Why an accepted sample (re-)initialised the filter instead of updating it."""

    FIRST_SAMPLE = "first_sample"
    TIME_GAP = "time_gap"
    """Longer than ``max_gap_s`` since the last accepted sample: the prediction is worthless."""
    CLOCK_JUMP_BACK = "clock_jump_back"
    """The source's clock went back by more than ``max_backward_jump_s`` (a vehicle reboot)."""
    OUTLIER_RUN = "outlier_run"
    """``max_consecutive_outliers`` samples in a row failed the gate: the filter, not the
    samples, is wrong (e.g. it was initialised on an outlier)."""


@dataclass(frozen=True, slots=True)
class SampleVerdict:
    """The outcome of one sample: accepted (``drop`` is None) or dropped for ``drop``.

    ``reset`` is set when the accepted sample re-initialised the filter.
    """

    accepted: bool
    drop: DropReason | None = None
    reset: ResetReason | None = None
    manoeuvre: bool = False
    """Accepted under the manoeuvre model: it failed the gate, as did the sample before it, and
    both passed the wider gate of a larger angular acceleration."""


ACCEPTED = SampleVerdict(accepted=True)
"""The common case, shared (verdicts are frozen) so that no object is built per sample."""
MANOEUVRE = SampleVerdict(accepted=True, manoeuvre=True)
DROPPED: Mapping[DropReason, SampleVerdict] = MappingProxyType(
    {reason: SampleVerdict(accepted=False, drop=reason) for reason in DropReason}
)
RESET: Mapping[ResetReason, SampleVerdict] = MappingProxyType(
    {reason: SampleVerdict(accepted=True, reset=reason) for reason in ResetReason}
)


@dataclass(frozen=True, slots=True)
class EstimatorCounters:
    """A snapshot of what an estimator did with its samples since it was built."""

    accepted: int = 0
    """Samples used, including those that re-initialised the filter."""
    not_finite: int = 0
    out_of_range: int = 0
    duplicate: int = 0
    out_of_order: int = 0
    outlier: int = 0
    reset_first_sample: int = 0
    reset_time_gap: int = 0
    reset_clock_jump_back: int = 0
    reset_outlier_run: int = 0
    manoeuvre: int = 0
    """Samples accepted under the manoeuvre model (counted in ``accepted`` too)."""

    @property
    def dropped(self) -> int:
        """All samples not used, whatever the reason."""
        return (
            self.not_finite + self.out_of_range + self.duplicate + self.out_of_order + self.outlier
        )


class Counters:
    """The live, mutable tally behind ``EstimatorCounters`` (owned by one estimator)."""

    __slots__ = ("accepted", "drops", "manoeuvres", "resets")

    def __init__(self) -> None:
        self.accepted = 0
        self.drops = dict.fromkeys(DropReason, 0)
        self.resets = dict.fromkeys(ResetReason, 0)
        self.manoeuvres = 0

    def snapshot(self) -> EstimatorCounters:
        """A frozen copy of the tally.

        The dicts hold every reason from the start, in the enums' order, which is the order of
        ``EstimatorCounters``' fields (checked at import): their values are read in order, with
        no lookup by enum member (an ``Enum``'s hash runs in Python; the status reads this at
        10 Hz and more).
        """
        counts = (self.accepted, *self.drops.values(), *self.resets.values(), self.manoeuvres)
        return EstimatorCounters(*counts)


def _check_counter_order() -> None:
    """``Counters.snapshot`` relies on this order: the fields follow the enums' members."""
    names = [
        "accepted",
        *(r.value for r in DropReason),
        *(f"reset_{r.value}" for r in ResetReason),
        "manoeuvre",
    ]
    if names != list(EstimatorCounters.__dataclass_fields__):
        raise TypeError(f"EstimatorCounters fields {list(EstimatorCounters.__dataclass_fields__)}")


_check_counter_order()


def require_positive(owner: object, names: tuple[str, ...]) -> None:
    """Raise ``ConfigError`` unless every attribute ``names`` of ``owner`` is finite and > 0."""
    for name in names:
        value = getattr(owner, name)
        if not (math.isfinite(value) and value > 0.0):
            raise ConfigError(f"{name} must be finite and > 0, got {value!r}")


def chi2_quantile(probability: float, dof: int) -> float:
    """Quantile of the chi-square distribution with 1 or 2 degrees of freedom (closed forms).

    Parameters
    ----------
    probability : float
        In (0, 1): the fraction of consistent innovations that must pass the gate.
    dof : int
        1 (one measured component) or 2 (two).

    Returns
    -------
    float
        The normalised innovation squared (NIS) below which ``probability`` of the mass lies:
        ``Phi^-1((1 + p) / 2)^2`` for 1 dof, ``-2 ln(1 - p)`` for 2 dof.
    """
    if not 0.0 < probability < 1.0:
        raise ConfigError(f"gate probability must be in (0, 1), got {probability!r}")
    if dof == 1:
        # Phi^-1((1 + p) / 2) = -Phi^-1((1 - p) / 2): the small tail keeps its digits.
        return NormalDist().inv_cdf(0.5 * (1.0 - probability)) ** 2
    if dof == 2:
        return -2.0 * math.log1p(-probability)
    raise ConfigError(f"chi-square quantile only for 1 or 2 dof here, got {dof!r}")


@dataclass(frozen=True, slots=True)
class SequencingConfig:
    """Time-order rules shared by the estimators (times in seconds of the source's clock)."""

    max_gap_s: float = 0.5
    """A longer gap since the last accepted sample re-initialises the filter."""
    max_backward_jump_s: float = 1.0
    """A sample older than the last accepted one by more than this is a clock reset (reboot),
    not a reordered sample: it re-initialises the filter."""
    gate_probability: float = 0.9999
    """Mahalanobis gate: the probability that a consistent sample passes (per axis)."""
    max_consecutive_outliers: int = 10
    """After this many gated samples in a row the next one re-initialises the filter."""
    manoeuvre_accel_scale: float = 0.0
    """The manoeuvre model: a gated sample is tried again with the process noise's acceleration
    std times this; when it and the gated sample before it pass that wider gate, it is taken (a
    manoeuvre, not a glitch). 0: off."""

    def __post_init__(self) -> None:
        require_positive(self, ("max_gap_s",))
        scale = self.manoeuvre_accel_scale
        if not (math.isfinite(scale) and (scale == 0.0 or scale > 1.0)):
            raise ConfigError(f"manoeuvre_accel_scale must be 0 (off) or > 1, got {scale!r}")
        if not (math.isfinite(self.max_backward_jump_s) and self.max_backward_jump_s >= 0.0):
            raise ConfigError(
                f"max_backward_jump_s must be finite and >= 0, got {self.max_backward_jump_s!r}"
            )
        chi2_quantile(self.gate_probability, 1)
        if self.max_consecutive_outliers < 1:
            raise ConfigError(
                f"max_consecutive_outliers must be >= 1, got {self.max_consecutive_outliers!r}"
            )


def classify_time(
    t: float, last_t: float | None, rules: SequencingConfig
) -> DropReason | ResetReason | None:
    """Decide from its time alone what a finite sample at ``t`` (s) is.

    Returns
    -------
    DropReason | ResetReason | None
        ``DUPLICATE`` or ``OUT_OF_ORDER`` to drop it, a ``ResetReason`` to initialise the filter
        from it, None to update the filter with it.
    """
    if last_t is None:
        return ResetReason.FIRST_SAMPLE
    dt = t - last_t
    if dt > rules.max_gap_s:
        return ResetReason.TIME_GAP
    if dt > 0.0:
        return None
    if dt == 0.0:
        return DropReason.DUPLICATE
    if -dt > rules.max_backward_jump_s:
        return ResetReason.CLOCK_JUMP_BACK
    return DropReason.OUT_OF_ORDER
