"""The numbers behind the tuning in docs/attitude-filter.md (seeded, deterministic).

1. filterpy's steady state of one roll axis at 100 Hz with the default noise: gain and standard
   deviations, with the rate measured and without.
2. A sweep of each noise setting on the synthetic stream (payload_ctrl.estimation.synthetic):
   RMS roll error now and predicted 60 ms ahead, and how many samples the gate dropped
   (the stream carries 11 true outliers).
Run: ``.venv/bin/python docs/tools/tune_attitude_filter.py``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

from payload_ctrl.app.wiring import controller_settings
from payload_ctrl.config import default_config
from payload_ctrl.estimation.angles import wrap_angle
from payload_ctrl.estimation.attitude import AttitudeFilter, AttitudeFilterConfig
from payload_ctrl.estimation.synthetic import Fault, LinkFaults, Sway, attitude_stream

HORIZON_S = 0.06
DT = 0.01


def steady_state(cfg: AttitudeFilterConfig, with_rate: bool) -> str:
    kf = KalmanFilter(dim_x=2, dim_z=2 if with_rate else 1)
    kf.F = np.array([[1.0, DT], [0.0, 1.0]])
    kf.Q = Q_discrete_white_noise(dim=2, dt=DT, var=cfg.roll_pitch_accel_std_rad_s2**2)
    if with_rate:
        kf.H = np.eye(2)
        kf.R = np.diag([cfg.roll_pitch_std_rad**2, cfg.rate_std_rad_s**2])
    else:
        kf.H = np.array([[1.0, 0.0]])
        kf.R = np.array([[cfg.roll_pitch_std_rad**2]])
    kf.P = np.eye(2)
    for _ in range(2000):
        kf.predict()
        kf.update(np.zeros((kf.dim_z, 1)))
    gain = np.array2string(kf.K, precision=3, suppress_small=True).replace("\n", "")
    return (
        f"K = {gain}, std angle {math.degrees(math.sqrt(kf.P[0, 0])):.3f} deg, "
        f"rate {math.degrees(math.sqrt(kf.P[1, 1])):.2f} deg/s"
    )


def score(cfg: AttitudeFilterConfig, send_rates: bool) -> tuple[float, float, int]:
    stream = attitude_stream(12.0, seed=11, faults=LinkFaults(send_rates=send_rates))
    f = AttitudeFilter(cfg)
    now, ahead = [], []
    for s in stream:
        v = f.update(s.sample)
        if v.accepted and v.reset is None and s.fault is Fault.NONE:
            est = f.latest()
            later = f.estimate_at(s.sample.time_boot_s + HORIZON_S)
            assert est is not None and later is not None
            now.append(wrap_angle(est.roll - s.true_angles[0]))
            ahead.append(later.roll - Sway().at(s.sample.time_boot_s + HORIZON_S)[0][0])

    def rms_deg(values: list[float]) -> float:
        return math.degrees(math.sqrt(sum(x * x for x in values) / len(values)))

    return rms_deg(now), rms_deg(ahead), f.counters().outlier


def main() -> None:
    base = controller_settings(default_config()).attitude_filter
    print("steady state, one roll axis at 100 Hz (filterpy)")
    print("  angle + rate:", steady_state(base, True))
    print("  angle only:  ", steady_state(base, False))
    sweeps: list[tuple[str, list[float]]] = [
        ("roll_pitch_accel_std_rad_s2", [0.5, 1.0, 2.0, 4.0, 8.0, 16.0]),
        ("roll_pitch_std_rad", [0.005, 0.01, 0.015, 0.03]),
        ("rate_std_rad_s", [0.03, 0.08, 0.2]),
    ]
    print(f"sweep: RMS roll error (deg) now / {HORIZON_S * 1000:.0f} ms ahead / gated samples")
    for name, values in sweeps:
        for value in values:
            cfg = replace(base, **{name: value})
            rates = "{:.3f} / {:.3f} / {}".format(*score(cfg, True))
            angles = "{:.3f} / {:.3f} / {}".format(*score(cfg, False))
            mark = " (default)" if value == getattr(base, name) else ""
            print(f"  {name} = {value:<6} rates: {rates:<22} angles only: {angles}{mark}")


if __name__ == "__main__":
    main()
