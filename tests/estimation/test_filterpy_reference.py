"""The plain-float filters give filterpy's KalmanFilter numbers (1e-9) on seeded sequences."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

from payload_ctrl.estimation.angles import (
    body_rates_to_euler_rates,
    euler_rates_to_body_rates,
    wrap_angle,
)
from payload_ctrl.estimation.attitude import AttitudeFilter
from payload_ctrl.estimation.constant_rate import white_noise_q
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.estimation.target_track import TargetTracker
from tests.estimation.helpers import present
from tests.settings import attitude_filter_config, target_track_config

TOL = 1e-9


def reference_axis(
    z0: float, zr: float, r_value: float, r_rate: float, rate_var0: float
) -> KalmanFilter:
    """A filterpy KalmanFilter initialised as the plain-float axis is."""
    kf = KalmanFilter(dim_x=2, dim_z=2)
    kf.x = np.array([[z0], [0.0 if math.isnan(zr) else zr]])
    kf.P = np.diag([r_value, rate_var0 if math.isnan(zr) else r_rate])
    return kf


def reference_step(
    kf: KalmanFilter,
    dt: float,
    accel_var: float,
    z: float,
    zr: float,
    r_value: float,
    r_rate: float,
    wrap: bool,
) -> None:
    """filterpy predict + update; an angle measurement is unwrapped next to the prediction."""
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = Q_discrete_white_noise(dim=2, dt=dt, var=accel_var)
    kf.predict(F=F, Q=Q)
    if wrap:
        z = float(kf.x[0, 0]) + wrap_angle(z - float(kf.x[0, 0]))
    if math.isnan(zr):
        kf.update(np.array([[z]]), R=np.array([[r_value]]), H=np.array([[1.0, 0.0]]))
    else:
        kf.update(np.array([[z], [zr]]), R=np.diag([r_value, r_rate]), H=np.eye(2))
    if wrap:
        kf.x[0, 0] = wrap_angle(float(kf.x[0, 0]))


def test_q_is_filterpys_discrete_white_noise():
    for dt, var in [(0.01, 16.0), (0.037, 0.25), (0.5, 3.0)]:
        q00, q01, q11 = white_noise_q(dt, var)
        Q = Q_discrete_white_noise(dim=2, dt=dt, var=var)
        assert np.allclose([[q00, q01], [q01, q11]], Q, rtol=1e-12, atol=0)


@pytest.mark.parametrize(
    ("seed", "rates"),
    [(1, "all"), (2, "none"), (3, "mixed"), (4, "yaw only")],
)
def test_attitude_filter_matches_filterpy(seed: int, rates: str):
    rng = np.random.default_rng(seed)
    cfg = attitude_filter_config(gate_probability=1 - 1e-12)
    f = AttitudeFilter(cfg)
    noise = cfg.axis_noise()
    refs = []
    t = 2.0
    yaw0 = 3.0  # the yaw crosses +-pi during the run
    for k in range(300):
        t += float(rng.uniform(0.005, 0.03))  # uneven sample times
        roll = 0.2 * math.sin(1.7 * t) + float(rng.normal(0, 0.01))
        pitch = 0.1 * math.cos(0.9 * t) + float(rng.normal(0, 0.01))
        yaw = wrap_angle(yaw0 + 0.8 * t + float(rng.normal(0, 0.01)))
        euler_rates = (0.34 * math.cos(1.7 * t), -0.09 * math.sin(0.9 * t), 0.8)
        body = euler_rates_to_body_rates(roll, pitch, *euler_rates)
        p, q, r = (w + float(v) for w, v in zip(body, rng.normal(0, 0.05, 3), strict=True))
        use = {"all": True, "none": False, "mixed": k % 3 != 0, "yaw only": False}[rates]
        if not use:
            p = q = math.nan
            r = r if rates == "yaw only" else math.nan
        sample = AttitudeSample(t, roll, pitch, yaw, p, q, r)
        verdict = f.update(sample)
        assert verdict.accepted
        zr = body_rates_to_euler_rates(roll, pitch, p, q, r) if use else (math.nan, math.nan, r)
        z = (roll, pitch, yaw)
        if k == 0:
            refs = [
                reference_axis(
                    wrap_angle(z[i]) if i != 1 else z[i],
                    zr[i],
                    n.value_std**2,
                    n.rate_std**2,
                    n.initial_rate_std**2,
                )
                for i, n in enumerate(noise)
            ]
            last_t = t
            continue
        for i, (kf, n) in enumerate(zip(refs, noise, strict=True)):
            reference_step(
                kf, t - last_t, n.accel_var, z[i], zr[i], n.value_std**2, n.rate_std**2, i != 1
            )
        last_t = t
        angles, rate_est, cov = present(f.posterior())
        for i, kf in enumerate(refs):
            assert abs(wrap_angle(angles[i] - kf.x[0, 0])) < TOL
            assert rate_est[i] == pytest.approx(kf.x[1, 0], abs=TOL)
            assert cov[i] == pytest.approx((kf.P[0, 0], kf.P[0, 1], kf.P[1, 1]), abs=TOL)
    # The prediction to a later time is filterpy's predict (on a copy).
    est = present(f.estimate_at(last_t + 0.08))
    for i, (kf, n) in enumerate(zip(refs, noise, strict=True)):
        F = np.array([[1.0, 0.08], [0.0, 1.0]])
        x = F @ kf.x
        P = F @ kf.P @ F.T + Q_discrete_white_noise(dim=2, dt=0.08, var=n.accel_var)
        angle = (est.roll, est.pitch, est.yaw)[i]
        assert abs(wrap_angle(angle - x[0, 0])) < TOL
        assert (est.roll_rate, est.pitch_rate, est.yaw_rate)[i] == pytest.approx(x[1, 0], abs=TOL)
        assert est.angle_var[i] == pytest.approx(P[0, 0], abs=TOL)
        assert est.rate_var[i] == pytest.approx(P[1, 1], abs=TOL)


def test_yaw_crossed_pi_in_the_reference_run():
    # Guard for the test above: its yaw really wraps (0.8 rad/s for >= 1.5 s from 3 rad).
    assert wrap_angle(3.0 + 0.8 * 3.5) < 0.0 < 3.0


def test_target_tracker_matches_filterpy():
    rng = np.random.default_rng(7)
    cfg = target_track_config(gate_probability=1 - 1e-12)
    tracker = TargetTracker(cfg)
    n = cfg.axis_noise()
    t = 0.5
    refs = []
    for k in range(200):
        t += float(rng.uniform(0.02, 0.1))
        px, py, pz = (float(v) for v in np.array([0.3, -0.1, 0.05]) * t + rng.normal(0, 0.01, 3))
        vx, vy, vz = (float(v) for v in rng.normal([0.3, -0.1, 0.05], 0.05))
        pos, vel = (px, py, pz), (vx, vy, vz)
        if k % 2:
            vel = (math.nan, math.nan, math.nan)
        assert tracker.update(t, pos, vel).accepted
        if k == 0:
            refs = [
                reference_axis(pos[i], vel[i], n.value_std**2, n.rate_std**2, n.initial_rate_std**2)
                for i in range(3)
            ]
            last_t = t
            continue
        for i, kf in enumerate(refs):
            reference_step(
                kf, t - last_t, n.accel_var, pos[i], vel[i], n.value_std**2, n.rate_std**2, False
            )
        last_t = t
        positions, velocities, cov = present(tracker.posterior())
        for i, kf in enumerate(refs):
            assert positions[i] == pytest.approx(kf.x[0, 0], abs=TOL)
            assert velocities[i] == pytest.approx(kf.x[1, 0], abs=TOL)
            assert cov[i] == pytest.approx((kf.P[0, 0], kf.P[0, 1], kf.P[1, 1]), abs=TOL)
