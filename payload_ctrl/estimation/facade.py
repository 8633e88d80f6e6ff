"""What the attitude filter and the target tracker share: one ``ConstantRateFilter3`` behind a
tuning, with the same read-outs (counters, last NIS, posterior) and reset."""

from __future__ import annotations

from typing import Generic, TypeVar

from payload_ctrl.estimation.constant_rate import ConstantRateFilter3
from payload_ctrl.estimation.gating import EstimatorCounters
from payload_ctrl.vectors import Vec3

ConfigT = TypeVar("ConfigT")


class FilterFacade(Generic[ConfigT]):
    """Base of the estimators: ``_config`` (the tuning) and ``_core`` (the three Kalman axes)."""

    __slots__ = ("_config", "_core")

    _config: ConfigT
    _core: ConstantRateFilter3

    @property
    def config(self) -> ConfigT:
        """The tuning in use."""
        return self._config

    @property
    def last_nis(self) -> Vec3:
        """Normalised innovation squared per axis of the last gated input (NaN after a reset)."""
        return self._core.last_nis

    def counters(self) -> EstimatorCounters:
        """A snapshot of accepted inputs, drops per reason and restarts per reason."""
        return self._core.counters()

    def reset(self) -> None:
        """Forget the state; the next accepted input initialises it."""
        self._core.reset()

    def posterior(self) -> tuple[Vec3, Vec3, tuple[Vec3, Vec3, Vec3]] | None:
        """``(values, rates, per-axis (P00, P01, P11))`` at the last accepted input; None before.

        For the attitude: roll, pitch, yaw (rad) and their Euler rates (rad/s); for a target:
        position (m) and velocity (m/s), per axis.
        """
        return None if self._core.time_s is None else self._core.state()
