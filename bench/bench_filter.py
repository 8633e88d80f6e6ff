"""Per-sample cost of the attitude filter and the target tracker, next to same-run floors.

Floors measured in this run: pymavlink's ``parse_buffer`` of an ATTITUDE stream (per message: what
the process pays anyway for each sample) and filterpy's ``KalmanFilter`` predict + update on the
same 2-state model (what the filter would cost with filterpy). Medians over repeated batches.
Run: ``.venv/bin/python bench/bench_filter.py``.
"""

from __future__ import annotations

import math
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, run by path

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from pymavlink.dialects.v20 import common as mavlink2

from payload_ctrl.estimation.attitude import AttitudeFilter
from payload_ctrl.estimation.clock import VehicleClock
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.estimation.synthetic import LinkFaults, attitude_stream
from payload_ctrl.estimation.target_track import TargetTracker
from tests.settings import attitude_filter_config, target_track_config

REPEATS = 15
BATCH = 2000


def median_us(run_batch: Callable[[], int]) -> float:
    """Median over ``REPEATS`` of (batch time / items in the batch), in microseconds."""
    run_batch()  # warm-up
    per_item = []
    for _ in range(REPEATS):
        t0 = time.perf_counter_ns()
        n = run_batch()
        per_item.append((time.perf_counter_ns() - t0) / n / 1000.0)
    return statistics.median(per_item)


def clean_samples(send_rates: bool) -> list[AttitudeSample]:
    faults = LinkFaults(
        send_rates=send_rates,
        outlier_probability=0.0,
        duplicate_probability=0.0,
        swap_probability=0.0,
        dropouts=(),
    )
    return [s.sample for s in attitude_stream(BATCH / faults.rate_hz, seed=1, faults=faults)]


def bench_attitude(samples: list[AttitudeSample]) -> float:
    def batch() -> int:
        f = AttitudeFilter(attitude_filter_config())
        update = f.update
        for s in samples:
            update(s)
        return len(samples)

    return median_us(batch)


def bench_estimate_at(samples: list[AttitudeSample]) -> float:
    f = AttitudeFilter(attitude_filter_config())
    for s in samples:
        f.update(s)
    t = samples[-1].time_boot_s + 0.05

    def batch() -> int:
        estimate_at = f.estimate_at
        for _ in range(BATCH):
            estimate_at(t)
        return BATCH

    return median_us(batch)


def bench_clock(samples: list[AttitudeSample]) -> float:
    arrivals = [
        (1000.0 + s.time_boot_s + 0.002 + 0.001 * (k % 7), s.time_boot_s)
        for k, s in enumerate(samples)
    ]

    def batch() -> int:
        clock = VehicleClock()
        observe = clock.observe
        for now, t_boot in arrivals:
            observe(now, t_boot)
        return len(arrivals)

    return median_us(batch)


def bench_filterpy(samples: list[AttitudeSample]) -> float:
    """One axis (roll, with its rate) through filterpy: predict + update per sample."""
    zs = [np.array([[s.roll], [s.roll_rate]]) for s in samples]
    dt = samples[1].time_boot_s - samples[0].time_boot_s

    def batch() -> int:
        kf = KalmanFilter(dim_x=2, dim_z=2)
        kf.F = np.array([[1.0, dt], [0.0, 1.0]])
        kf.Q = Q_discrete_white_noise(dim=2, dt=dt, var=16.0)
        kf.H = np.eye(2)
        kf.R = np.diag([0.015**2, 0.08**2])
        for z in zs:
            kf.predict()
            kf.update(z)
        return len(zs)

    return median_us(batch)


def attitude_bytes(samples: list[AttitudeSample]) -> bytes:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    return b"".join(
        mav.attitude_encode(
            round(s.time_boot_s * 1000),
            s.roll,
            s.pitch,
            s.yaw,
            s.roll_rate,
            s.pitch_rate,
            s.yaw_rate,
        ).pack(mav)
        for s in samples
    )


def bench_parse(stream: bytes, count: int) -> float:
    def batch() -> int:
        parser = mavlink2.MAVLink(None)
        messages = parser.parse_buffer(stream)
        assert messages is not None and len(messages) == count
        return count

    return median_us(batch)


def bench_tracker() -> tuple[float, float]:
    positions = [(0.1 + 0.3 * k / 30, 0.05, 0.3 + 0.001 * math.sin(k)) for k in range(BATCH)]

    def batch() -> int:
        tracker = TargetTracker(target_track_config())
        for k, p in enumerate(positions):
            tracker.update(k / 30, p)
        return len(positions)

    # one second of a target drifting at 0.3 m/s near the arm
    tracker = TargetTracker(target_track_config())
    for k, p in enumerate(positions[:30]):
        tracker.update(k / 30, p)
    now = 29 / 30

    def intercepts() -> int:
        for _ in range(BATCH // 10):
            tracker.intercept(now, lambda p: 0.15 + math.dist(p, (0.3, 0.0, 0.2)) / 0.5)
        return BATCH // 10

    return median_us(batch), median_us(intercepts)


def import_cost(module: str) -> tuple[float, float]:
    """Seconds and MB of resident memory a fresh interpreter spends importing ``module``."""

    def run(code: str) -> tuple[float, float]:
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout.split()
        return float(out[0]), float(out[1])

    # Resident memory from /proc (Linux): ru_maxrss would carry over the parent's across exec.
    probe = (
        "import time; t = time.perf_counter(); {}; s = time.perf_counter() - t; "
        "rss = [l for l in open('/proc/self/status') if l.startswith('VmRSS')][0].split()[1]; "
        "print(s, int(rss) / 1024)"
    )
    bare_s, bare_mb = run(probe.format("pass"))
    s, mb = run(probe.format(f"import {module}"))
    return s - bare_s, mb - bare_mb


def main() -> None:
    with_rates = clean_samples(send_rates=True)
    angles_only = clean_samples(send_rates=False)
    stream = attitude_bytes(with_rates)

    parse = bench_parse(stream, len(with_rates))
    ours = bench_attitude(with_rates)
    ours_angles = bench_attitude(angles_only)
    estimate = bench_estimate_at(with_rates)
    clock = bench_clock(with_rates)
    filterpy_axis = bench_filterpy(with_rates)
    track, intercept = bench_tracker()
    ours_import = import_cost("payload_ctrl.estimation.attitude")
    filterpy_import = import_cost("filterpy.kalman")

    print(f"attitude filter bench (median of {REPEATS} batches of {BATCH} samples, us/sample)")
    print(f"  floor: pymavlink parse_buffer, ATTITUDE stream  {parse:7.2f} us/message")
    print(f"  floor: filterpy KalmanFilter predict+update     {filterpy_axis:7.2f} us (ONE axis)")
    print(f"  AttitudeFilter.update, 3 axes, angles + rates   {ours:7.2f} us")
    print(f"  AttitudeFilter.update, 3 axes, angles only      {ours_angles:7.2f} us")
    print(f"  AttitudeFilter.estimate_at (prediction)          {estimate:7.2f} us")
    print(f"  VehicleClock.observe                            {clock:7.2f} us")
    print(f"  TargetTracker.update, 3 axes                    {track:7.2f} us")
    print(f"  TargetTracker.intercept                         {intercept:7.2f} us")
    print("ratios")
    print(f"  update / parse_buffer                           {ours / parse:7.2f} x")
    per_sample = ours + estimate + clock
    print(f"  (observe + update + estimate_at) / parse_buffer {per_sample / parse:7.2f} x")
    print(f"  filterpy, 3 axes / update                       {3 * filterpy_axis / ours:7.1f} x")
    print("import (fresh interpreter, minus a bare one)")
    for name, (seconds, mb) in (
        ("payload_ctrl.estimation.attitude", ours_import),
        ("filterpy.kalman", filterpy_import),
    ):
        print(f"  {name:<34}{seconds:6.3f} s  {mb:6.1f} MB")


if __name__ == "__main__":
    main()
