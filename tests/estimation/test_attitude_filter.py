"""Attitude filter behaviour on seeded synthetic streams: errors against the truth, drops, NEES."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise
from filterpy.stats import NEES
from scipy.stats import chi2

from payload_ctrl.errors import ConfigError, InvalidInputError
from payload_ctrl.estimation.angles import euler_rates_to_body_rates, wrap_angle
from payload_ctrl.estimation.attitude import AttitudeFilter, AttitudeFilterConfig
from payload_ctrl.estimation.gating import DropReason, ResetReason, SampleVerdict
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.estimation.synthetic import Fault, LinkFaults, Sway, attitude_stream
from tests.estimation.helpers import present
from tests.settings import attitude_filter_config


def rms(values: list[float]) -> float:
    return math.sqrt(sum(v * v for v in values) / len(values))


def run(stream):
    f = AttitudeFilter(attitude_filter_config())
    verdicts = [f.update(s.sample) for s in stream]
    return f, verdicts


@pytest.mark.parametrize("send_rates", [True, False])
def test_synthetic_stream_every_fault_is_caught_and_the_error_is_bounded(send_rates: bool):
    faults = LinkFaults(send_rates=send_rates)
    stream = attitude_stream(12.0, seed=11, faults=faults)
    f = AttitudeFilter(attitude_filter_config())
    errors: list[list[float]] = [[], [], []]
    raw: list[list[float]] = [[], [], []]
    settled: list[float] = []  # errors 0.1 s or more after a dropout or a restart
    last_gap_end = 0.0
    for s in stream:
        previous = f.last_sample_time_s
        v = f.update(s.sample)
        if previous is None or (v.accepted and s.sample.time_boot_s - previous > 0.05):
            last_gap_end = s.sample.time_boot_s
        expected = {
            Fault.OUTLIER: DropReason.OUTLIER,
            Fault.DUPLICATE: DropReason.DUPLICATE,
            Fault.LATE: DropReason.OUT_OF_ORDER,
            Fault.NONE: None,
        }[s.fault]
        assert v.drop is expected, (s.sample.time_boot_s, s.fault, v)
        if s.fault is Fault.NONE and v.reset is None:
            est = present(f.latest())
            assert est is not None
            measured = (s.sample.roll, s.sample.pitch, s.sample.yaw)
            for i, angle in enumerate((est.roll, est.pitch, est.yaw)):
                errors[i].append(wrap_angle(angle - s.true_angles[i]))
                raw[i].append(wrap_angle(measured[i] - s.true_angles[i]))
                if s.sample.time_boot_s - last_gap_end >= 0.1:
                    settled.append(errors[i][-1])
    c = f.counters()
    by_fault = {k: sum(s.fault is k for s in stream) for k in Fault}
    assert c.outlier == by_fault[Fault.OUTLIER] > 5
    assert c.duplicate == by_fault[Fault.DUPLICATE] > 5
    assert c.out_of_order == by_fault[Fault.LATE] > 5
    # The 0.8 s dropout is longer than max_gap_s and restarts the filter; the 0.25 s one does not.
    assert (c.reset_first_sample, c.reset_time_gap) == (1, 1)
    assert c.accepted + c.dropped == len(stream)
    # Vibration and noise visibly reduced: RMS error at least 3x (rates) / 2x (angles only) lower.
    factor = 3.0 if send_rates else 2.0
    for i in range(3):
        assert rms(errors[i]) * factor < rms(raw[i])
    # Bounds: 2 deg just after the 0.25 s dropout (10 deg sway at 0.5 Hz predicted blind),
    # 0.75 deg (rates) / 1 deg (angles only) once settled.
    assert max(abs(e) for axis in errors for e in axis) < math.radians(2.0)
    assert max(abs(e) for e in settled) < math.radians(0.75 if send_rates else 1.0)
    # The yaw did cross +-pi and was tracked on the circle (no 2 pi error anywhere).
    yaws = [s.true_angles[2] for s in stream]
    assert min(yaws) < -3.0 and max(yaws) > 3.0


def test_prediction_to_actuation_time_beats_holding_the_last_sample():
    stream = attitude_stream(8.0, seed=5, faults=LinkFaults(outlier_probability=0.0))
    f = AttitudeFilter(attitude_filter_config())
    horizon = 0.06  # when the arm will act, after wire and servo delays (s)
    predicted, held = [], []
    last_raw = None
    for s in stream:
        if f.update(s.sample).accepted:
            last_raw = s.sample
        if f.latest() is None or last_raw is None or s.fault is not Fault.NONE:
            continue
        t = s.sample.time_boot_s + horizon
        true_roll = Sway().at(t)[0][0]
        predicted.append(present(f.estimate_at(t)).roll - true_roll)
        held.append(last_raw.roll - true_roll)
    assert rms(predicted) * 3 < rms(held)


def test_estimate_at_does_not_change_the_filter_and_reports_age():
    f = AttitudeFilter(attitude_filter_config())
    assert f.estimate_at(1.0) is None
    assert f.latest() is None
    f.update(AttitudeSample(1.0, 0.1, 0.0, 0.0, 0.5, 0.0, 0.0))
    f.update(AttitudeSample(1.01, 0.105, 0.0, 0.0, 0.5, 0.0, 0.0))
    before = present(f.posterior())
    est = present(f.estimate_at(1.11))
    assert present(f.posterior()) == before
    assert est.age_s == pytest.approx(0.1)
    assert est.roll == pytest.approx(0.105 + 0.1 * 0.5, abs=2e-3)
    assert est.angle_var[0] > present(f.latest()).angle_var[0]  # uncertainty grows with the horizon
    with pytest.raises(InvalidInputError):
        present(f.estimate_at(math.nan))


def test_delay_moves_the_sample_to_its_effective_time():
    f = AttitudeFilter(attitude_filter_config())
    f.update(AttitudeSample(5.0, 0.0, 0.0, 0.0, delay_s=0.02, source="X"))
    assert f.last_sample_time_s == pytest.approx(4.98)
    # Same effective time from another source: a duplicate of the same estimate.
    v = f.update(AttitudeSample(4.98, 0.0, 0.0, 0.0))
    assert v.drop is DropReason.DUPLICATE


@pytest.mark.parametrize(
    ("sample", "reason"),
    [
        (AttitudeSample(2.0, math.nan, 0.0, 0.0), DropReason.NOT_FINITE),
        (AttitudeSample(2.0, 0.0, math.inf, 0.0), DropReason.NOT_FINITE),
        (AttitudeSample(math.inf, 0.0, 0.0, 0.0), DropReason.NOT_FINITE),
        (AttitudeSample(2.0, 0.0, 0.0, 0.0, roll_rate=-math.inf), DropReason.NOT_FINITE),
        (AttitudeSample(2.0, 0.0, 0.0, 0.0, delay_s=math.nan), DropReason.NOT_FINITE),
        (AttitudeSample(2.0, 0.0, 0.0, 0.0, delay_s=-0.1), DropReason.OUT_OF_RANGE),
        (AttitudeSample(2.0, 0.0, 1.6, 0.0), DropReason.OUT_OF_RANGE),
        (AttitudeSample(2.0, 7.0, 0.0, 0.0), DropReason.OUT_OF_RANGE),
        (AttitudeSample(2.0, 0.0, 0.0, -6.5), DropReason.OUT_OF_RANGE),
        (AttitudeSample(-1.0, 0.0, 0.0, 0.0), DropReason.OUT_OF_RANGE),
        (AttitudeSample(0.9, 0.0, 0.0, 0.0), DropReason.OUT_OF_ORDER),
        (AttitudeSample(1.0, 0.0, 0.0, 0.0), DropReason.DUPLICATE),
        (AttitudeSample(1.01, 0.4, 0.0, 0.0), DropReason.OUTLIER),
    ],
)
def test_bad_samples_are_dropped_counted_and_change_nothing(sample, reason):
    f = AttitudeFilter(attitude_filter_config())
    f.update(AttitudeSample(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    before = (present(f.posterior()), f.last_sample_time_s)
    v = f.update(sample)
    assert (v.accepted, v.drop, v.reset) == (False, reason, None)
    assert (present(f.posterior()), f.last_sample_time_s) == before
    counts = f.counters()
    assert getattr(counts, reason.value) == 1
    assert counts.dropped == 1 and counts.accepted == 1


def test_vehicle_reboot_restarts_the_filter_and_a_gap_too():
    f = AttitudeFilter(attitude_filter_config())
    for k in range(10):
        f.update(AttitudeSample(100.0 + 0.01 * k, 0.2, 0.0, 1.0))
    v = f.update(AttitudeSample(3.0, -0.1, 0.05, -2.0))  # the clock restarted
    assert v.reset is ResetReason.CLOCK_JUMP_BACK and v.accepted
    assert present(f.latest()).roll == pytest.approx(-0.1)
    v = f.update(AttitudeSample(3.6, 0.1, 0.05, -2.0))  # 0.6 s > max_gap_s
    assert v.reset is ResetReason.TIME_GAP
    assert present(f.latest()).roll == pytest.approx(0.1)
    c = f.counters()
    assert (c.reset_first_sample, c.reset_clock_jump_back, c.reset_time_gap) == (1, 1, 1)


def test_a_run_of_outliers_means_the_filter_is_wrong_and_restarts_it():
    cfg = attitude_filter_config(max_consecutive_outliers=4)
    f = AttitudeFilter(cfg)
    f.update(AttitudeSample(1.0, 0.6, 0.0, 0.0))  # initialised on a spike
    verdicts = [f.update(AttitudeSample(1.0 + 0.01 * k, 0.0, 0.0, 0.0)) for k in range(1, 7)]
    assert [v.drop for v in verdicts[:4]] == [DropReason.OUTLIER] * 4
    assert verdicts[4].reset is ResetReason.OUTLIER_RUN
    assert verdicts[5].accepted and verdicts[5].reset is None
    assert abs(present(f.latest()).roll) < 1e-3


def pitch_up_at_the_accel_limit(f: AttitudeFilter) -> list[SampleVerdict]:
    """Hover, then the pitch rate ramps at 19.2 rad/s^2 (ArduPilot's default ATC_ACCEL_P_MAX)
    to 2 rad/s and back, sampled with rates at 50 Hz: the verdicts of the manoeuvre."""
    dt, accel, pitch, rate = 0.02, 19.2, 0.0, 0.0
    for k in range(50):
        f.update(AttitudeSample(1.0 + dt * k, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    verdicts = []
    t = 1.0 + dt * 49
    for k in range(30):
        push = accel if k < 5 else -accel if 10 <= k < 15 else 0.0
        rate += push * dt
        pitch += rate * dt
        t += dt
        verdicts.append(f.update(AttitudeSample(t, 0.0, pitch, 0.0, 0.0, rate, 0.0)))
    estimate = present(f.latest())
    assert abs(estimate.pitch - pitch) < 0.01 and abs(estimate.pitch_rate - rate) < 0.1
    return verdicts


def test_a_manoeuvre_at_the_autopilots_accel_limit_is_followed_not_restarted_after():
    verdicts = pitch_up_at_the_accel_limit(AttitudeFilter(attitude_filter_config()))
    dropped = [v for v in verdicts if not v.accepted]
    assert len(dropped) <= 2, "the first sample of each ramp, at most"
    assert any(v.manoeuvre for v in verdicts)
    assert not any(v.reset for v in verdicts)
    off = pitch_up_at_the_accel_limit(
        AttitudeFilter(attitude_filter_config(manoeuvre_accel_scale=0))
    )
    assert sum(1 for v in off if not v.accepted) > len(dropped), "without it: dropped as outliers"


def test_a_lone_spike_is_still_an_outlier_and_two_unlike_samples_are_no_manoeuvre():
    f = AttitudeFilter(attitude_filter_config())
    for k in range(50):
        f.update(AttitudeSample(1.0 + 0.02 * k, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    spike = f.update(AttitudeSample(2.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0))  # 29 deg
    assert spike.drop is DropReason.OUTLIER
    # rate glitches each within the manoeuvre model, but one up, one down: no manoeuvre
    up = f.update(AttitudeSample(2.02, 0.0, 0.0, 0.0, 1.5, 0.0, 0.0))
    down = f.update(AttitudeSample(2.04, 0.0, 0.0, 0.0, -1.5, 0.0, 0.0))
    assert (up.drop, down.drop) == (DropReason.OUTLIER, DropReason.OUTLIER)
    assert f.counters().manoeuvre == 0
    for k in range(5):
        assert f.update(AttitudeSample(2.06 + 0.02 * k, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)).accepted
    assert abs(present(f.latest()).roll) < 1e-3 and abs(present(f.latest()).roll_rate) < 0.05


def test_reset_forgets_the_attitude():
    f = AttitudeFilter(attitude_filter_config())
    f.update(AttitudeSample(1.0, 0.1, 0.0, 0.0))
    f.reset()
    assert f.latest() is None
    assert f.update(AttitudeSample(0.5, 0.0, 0.0, 0.0)).reset is ResetReason.FIRST_SAMPLE


@pytest.mark.parametrize(
    "change",
    [
        {"roll_pitch_std_rad": 0.0},
        {"rate_std_rad_s": math.nan},
        {"yaw_accel_std_rad_s2": -1.0},
        {"gate_probability": 1.0},
        {"max_gap_s": 0.0},
        {"max_consecutive_outliers": 0},
        {"max_backward_jump_s": math.inf},
        {"manoeuvre_accel_scale": 0.5},
        {"manoeuvre_accel_scale": math.nan},
    ],
)
def test_bad_config_is_refused(change):
    with pytest.raises(ConfigError):
        replace(attitude_filter_config(), **change)


def test_tilt_of_an_estimate():
    f = AttitudeFilter(attitude_filter_config())
    f.update(AttitudeSample(1.0, math.radians(30), math.radians(40), 0.0))
    tilt = math.degrees(present(f.latest()).tilt_rad)
    assert tilt == pytest.approx(math.degrees(math.acos(math.cos(0.5236) * math.cos(0.6981))), 1e-3)


def simulate_consistent(rng, cfg: AttitudeFilterConfig, steps: int, dt: float, rates: bool):
    """Truth from the filter's own process model, measurements with its own noise."""
    noise = cfg.axis_noise()
    x = np.zeros((3, 2))
    x[:, 1] = rng.normal(0, 0.05, 3)
    truth, samples = [], []
    for k in range(steps):
        if k:
            for i, n in enumerate(noise):
                a = rng.normal(0.0, math.sqrt(n.accel_var))
                x[i] = [x[i, 0] + dt * x[i, 1] + 0.5 * dt * dt * a, x[i, 1] + dt * a]
        truth.append(x.copy())
        z = [x[i, 0] + rng.normal(0.0, n.value_std) for i, n in enumerate(noise)]
        zr = [x[i, 1] + rng.normal(0.0, n.rate_std) for i, n in enumerate(noise)]
        if rates:
            # The filter wants body rates: send the body rates of the noisy Euler rates.
            body = euler_rates_to_body_rates(z[0], z[1], *zr)
        else:
            body = (math.nan, math.nan, math.nan)
        samples.append(AttitudeSample(1.0 + k * dt, z[0], z[1], wrap_angle(z[2]), *body))
    return truth, samples


@pytest.mark.parametrize("rates", [True, False])
def test_nees_within_the_95_percent_band(rates: bool):
    """Normalised estimation error squared over 40 runs: the filter's covariance is honest."""
    cfg = attitude_filter_config(roll_pitch_accel_std_rad_s2=0.5, yaw_accel_std_rad_s2=0.5)
    # The gate must not bias the test: it is exercised elsewhere.
    cfg = replace(cfg, gate_probability=1 - 1e-12)
    rng = np.random.default_rng(2024)
    runs, steps, dim = 40, 150, 6
    nees = np.zeros((runs, steps - 1))
    for run_index in range(runs):
        truth, samples = simulate_consistent(rng, cfg, steps, 0.01, rates)
        f = AttitudeFilter(cfg)
        estimates, covariances, truths = [], [], []
        for k, (x, s) in enumerate(zip(truth, samples, strict=True)):
            assert f.update(s).accepted
            if k == 0:
                continue
            angles, est_rates, cov = present(f.posterior())
            est = np.array([[angles[i], est_rates[i]] for i in range(3)]).ravel()
            t = x.copy()
            t[2, 0] = est[4] + wrap_angle(t[2, 0] - est[4])  # yaw error on the circle
            P = np.zeros((dim, dim))
            for i, (p00, p01, p11) in enumerate(cov):
                P[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = [[p00, p01], [p01, p11]]
            estimates.append(est)
            covariances.append(P)
            truths.append(t.ravel())
        nees[run_index] = NEES(np.array(truths), np.array(estimates), covariances)
    lo, hi = chi2.ppf([0.025, 0.975], runs * dim) / runs
    average = nees.mean(axis=0)
    inside = np.mean((average >= lo) & (average <= hi))
    print(
        f"NEES mean {average.mean():.2f} (dim {dim}), {inside:.0%} of steps in [{lo:.2f}, {hi:.2f}]"
    )
    assert inside >= 0.9, (inside, lo, hi, average.min(), average.max())
    assert 0.9 * dim < average.mean() < 1.1 * dim


def test_the_filters_q_is_what_the_nees_simulation_assumes():
    # The simulation above draws a piecewise-constant acceleration per step: filterpy's model.
    a = 2.0
    dt = 0.01
    G = np.array([[0.5 * dt * dt], [dt]])
    assert np.allclose(G @ G.T * a * a, Q_discrete_white_noise(2, dt, a * a))


def test_importing_the_estimators_does_not_import_filterpy():
    code = (
        "import sys, payload_ctrl.estimation.attitude, payload_ctrl.estimation.target_track, "
        "payload_ctrl.estimation.clock; "
        "print(sorted(m for m in ('filterpy', 'scipy', 'matplotlib', 'numpy') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


REPLAY = """
import sys
from payload_ctrl.estimation import AttitudeFilter
from payload_ctrl.estimation.synthetic import attitude_stream
from payload_ctrl.app.wiring import controller_settings
from payload_ctrl.config import default_config
f = AttitudeFilter(controller_settings(default_config()).attitude_filter)
verdicts = [f.update(s.sample) for s in attitude_stream(4.0, seed=int(sys.argv[1]))]
print(repr((verdicts, f.posterior(), f.estimate_at(5.2), f.counters())))
"""


def test_same_samples_give_identical_results_twice_and_across_processes():
    def replay(seed: int, hash_seed: str) -> str:
        env = {"PYTHONHASHSEED": hash_seed, "PATH": "/usr/bin:/bin"}
        return subprocess.run(
            [sys.executable, "-c", REPLAY, str(seed)],
            capture_output=True,
            text=True,
            check=True,
            env=env,
        ).stdout

    first = replay(3, "0")
    assert first == replay(3, "12345")
    assert first != replay(4, "0")  # the seed matters, so equality above means something
    # And in this process, from the same stream:
    stream = attitude_stream(4.0, seed=3)
    f = AttitudeFilter(attitude_filter_config())
    verdicts = [f.update(s.sample) for s in stream]
    here = repr((verdicts, f.posterior(), f.estimate_at(5.2), f.counters()))
    assert first.strip() == here


RETUNED = attitude_filter_config(
    roll_pitch_accel_std_rad_s2=1.0, roll_pitch_std_rad=0.05, rate_std_rad_s=0.2, max_gap_s=0.3
)


def _feed(f: AttitudeFilter, samples: list[AttitudeSample]) -> list[tuple[object, object]]:
    return [(f.update(s), f.posterior()) for s in samples]


@pytest.mark.parametrize("seed", [3, 8])
def test_retune_keeps_the_estimate_and_the_next_sample_uses_the_new_tuning(seed: int):
    samples = [s.sample for s in attitude_stream(3.0, seed=seed)]
    head, tail = samples[:150], samples[150:170]
    retuned, untouched, round_trip = (AttitudeFilter(attitude_filter_config()) for _ in range(3))
    for f in (retuned, untouched, round_trip):
        _feed(f, head)
    t = present(untouched.latest()).time_boot_s
    counters = untouched.counters()
    retuned.retune(RETUNED)
    round_trip.retune(RETUNED)
    round_trip.retune(attitude_filter_config())
    # the state is kept: the same estimate at the last sample, no re-initialisation
    assert retuned.config == RETUNED
    assert retuned.estimate_at(t) == untouched.estimate_at(t)
    assert retuned.counters() == counters
    # tuning back restores the behaviour exactly; the new tuning changes it from the next sample
    expected = _feed(untouched, tail)
    assert _feed(round_trip, tail) == expected
    assert _feed(retuned, tail) != expected
