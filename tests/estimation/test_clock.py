"""Vehicle clock offset: minimum of the delays, drift, reboots, late messages, bad times."""

from __future__ import annotations

import math
import random
from dataclasses import replace

import pytest

from payload_ctrl.errors import ConfigError
from payload_ctrl.estimation.clock import ClockEvent, VehicleClock, VehicleClockConfig
from tests.estimation.helpers import present

OFFSET = 1000.0  # companion time minus vehicle time (s)


def latencies(rng: random.Random, n: int, floor: float = 0.001) -> list[float]:
    """Link delays: a floor plus an exponential tail (mean 5 ms), a few long stalls."""
    return [
        floor + rng.expovariate(200.0) + (0.3 if rng.random() < 0.01 else 0.0) for _ in range(n)
    ]


def test_offset_is_the_fastest_message_and_maps_both_ways():
    rng = random.Random(1)
    clock = VehicleClock(VehicleClockConfig(min_latency_s=0.001))
    events = []
    for k, delay in enumerate(latencies(rng, 500)):
        t_boot = 10.0 + 0.01 * k
        events.append(clock.observe(t_boot + OFFSET + delay, t_boot))
    assert events[0] is ClockEvent.FIRST
    assert set(events[1:]) == {ClockEvent.TRACKING}
    assert present(clock.offset_s) == pytest.approx(OFFSET, abs=5e-4)
    assert present(clock.to_vehicle(2000.0)) == pytest.approx(1000.0, abs=5e-4)
    assert present(clock.to_companion(5.0)) == pytest.approx(1005.0, abs=5e-4)
    assert clock.counters().observed == 500


@pytest.mark.parametrize("ppm", [-100.0, 100.0])
def test_drifting_vehicle_clock_is_followed(ppm: float):
    rng = random.Random(2)
    clock = VehicleClock()
    rate = 1.0 + ppm * 1e-6  # vehicle seconds per companion second

    def vehicle_time(now: float) -> float:
        return (now - OFFSET) * rate

    worst = 0.0
    for k, delay in enumerate(latencies(rng, 20_000)):
        sent = OFFSET + 50.0 + 0.03 * k  # 10 minutes at ~33 Hz
        clock.observe(sent + delay, vehicle_time(sent))
        if k > 100:
            now = sent + delay
            worst = max(worst, abs(present(clock.to_vehicle(now)) - vehicle_time(now)))
    # The latency floor (1 ms) plus the drift between fast messages.
    assert worst < 0.003


def test_vehicle_reboot_is_detected_and_the_offset_reanchored():
    clock = VehicleClock()
    for k in range(100):
        clock.observe(500.0 + 0.01 * k, 300.0 + 0.01 * k)
    assert present(clock.offset_s) == pytest.approx(200.0)
    assert clock.observe(510.0, 2.0) is ClockEvent.RESET
    assert present(clock.offset_s) == pytest.approx(508.0)
    assert clock.observe(510.01, 2.01) is ClockEvent.TRACKING
    assert clock.counters().resets == 1


def test_reboot_hidden_in_an_outage_needs_a_run_of_late_samples():
    cfg = VehicleClockConfig(late_samples_to_reset=5)
    clock = VehicleClock(cfg)
    for k in range(100):
        clock.observe(500.0 + 0.01 * k, 300.0 + 0.01 * k)
    # 60 s of silence; the vehicle rebooted 50 s ago, so its clock reads 50 s, not 360 s.
    events = [clock.observe(561.0 + 0.01 * k, 350.0 + 0.01 * k) for k in range(6)]
    assert events[:4] == [ClockEvent.LATE] * 4
    assert events[4] is ClockEvent.RESET
    assert events[5] is ClockEvent.TRACKING
    assert present(clock.offset_s) == pytest.approx(211.0)


def test_a_short_stall_is_late_and_does_not_move_the_offset():
    clock = VehicleClock()
    for k in range(100):
        clock.observe(500.0 + 0.01 * k, 300.0 + 0.01 * k)
    # A two-second buffer flushed at once: three old messages arrive late.
    late = [clock.observe(503.0, 300.99 + 0.01 * k) for k in range(3)]
    assert late == [ClockEvent.LATE] * 3
    assert present(clock.offset_s) == pytest.approx(200.0, abs=1e-3)
    assert clock.counters().late == 3


def test_bad_times_are_rejected_and_change_nothing():
    clock = VehicleClock()
    assert clock.observe(math.nan, 1.0) is ClockEvent.REJECTED
    assert clock.offset_s is None and clock.to_vehicle(1.0) is None
    assert clock.to_companion(1.0) is None
    clock.observe(10.0, 1.0)
    assert clock.observe(11.0, math.inf) is ClockEvent.REJECTED
    assert clock.offset_s == pytest.approx(9.0)
    assert clock.counters().rejected == 2


@pytest.mark.parametrize(
    "change",
    [
        {"drift_allowance": -1e-4},
        {"drift_allowance": math.nan},
        {"reset_jump_s": 0.0},
        {"late_samples_to_reset": 0},
        {"min_latency_s": -0.001},
    ],
)
def test_bad_clock_config_is_refused(change):
    with pytest.raises(ConfigError):
        replace(VehicleClockConfig(), **change)
