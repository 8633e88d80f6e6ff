"""The world the capture flies in: the deck's seaway, the GNSS wander, the vehicle's hold in
Dryden turbulence at both autopilots' defaults, and the companion's steering over the object."""

from __future__ import annotations

import math
import statistics

import pytest

from payload_ctrl.vectors import Vec3
from sitl_scripts.deck import SEA_STATE_HS_M, Deck, Drift, peak_frequency_rad_s
from sitl_scripts.dryden import intensities
from sitl_scripts.flight import HOLD_GAINS, Quadcopter, Wind
from sitl_scripts.position_source import GPS, RTK, PositionSource
from sitl_scripts.steering import Steering


@pytest.mark.parametrize("hs", [SEA_STATE_HS_M[2][0], 0.5, SEA_STATE_HS_M[3][1]])
def test_the_deck_heaves_with_the_seas_significant_height_and_is_seeded(hs):
    deck = Deck(hs, seed=3)
    heave = [deck.motion(k * 0.1)[0] for k in range(20000)]
    assert 4.0 * statistics.pstdev(heave) == pytest.approx(hs, rel=0.1)  # Hs = 4 sigma
    rolls = [abs(deck.motion(k * 0.1)[1]) for k in range(2000)]
    assert 0.0 < max(rolls) < math.radians(20.0)
    assert Deck(hs, seed=3).at(7.3) == deck.at(7.3) != Deck(hs, seed=4).at(7.3)


def test_the_peak_period_follows_the_height_and_a_flat_sea_is_refused():
    assert 2 * math.pi / peak_frequency_rad_s(0.5) == pytest.approx(3.53, abs=0.05)
    with pytest.raises(ValueError):
        Deck(0.0)


def test_a_drift_moves_at_its_velocity():
    assert Drift((1.0, 2.0, 0.0), (0.3, 0.0, 0.0)).at(10.0) == pytest.approx((4.0, 2.0, 0.0))


@pytest.mark.parametrize("model", [GPS, RTK])
def test_the_estimate_wanders_by_the_sources_sigma_and_slowly(model):
    source = PositionSource(model, seed=2)
    xs, steps = [], []
    for _ in range(60000):  # 10 min at 100 Hz
        before = source.error_m[0]
        source.step(0.01)
        xs.append(source.error_m[0])
        steps.append(abs(xs[-1] - before))
    assert 0.5 * model.sigma_xy_m < statistics.pstdev(xs) < 1.5 * model.sigma_xy_m
    assert max(steps) / 0.01 < 0.2 * model.sigma_xy_m / 0.02 * 0.02 + 0.05  # cm/s, not jumps


def _hover(autopilot: str, sigma: float, seed: int, source: PositionSource | None = None):
    quad = Quadcopter(
        position_m=(0.0, 0.0, -1.0),
        armed=True,
        landed=False,
        wind=Wind((4.0, 0.0, 0.0), sigma, 3.05, seed=seed),
        gains=HOLD_GAINS[autopilot],
        source=source,
    )
    quad.hold_here()
    errors, accels, rates = [], [], (0.0, 0.0)
    for k in range(6000):  # 12 s at 500 Hz
        quad.step(0.002)
        if k > 2500:
            errors.append(math.hypot(quad.position_m[0], quad.position_m[1]))
            accels.append(
                max(abs(a - b) for a, b in zip(quad.rates_rad_s[:2], rates, strict=True)) / 0.002
            )
        rates = quad.rates_rad_s[:2]
    return errors, accels


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_the_hold_rides_out_a_steady_wind_and_wanders_with_the_turbulence(autopilot):
    calm, _ = _hover(autopilot, 0.0, 1)
    assert max(calm) < 0.05  # the integrator takes the mean wind's drag
    light, accels = _hover(autopilot, intensities(3.05, 4.0)[0], 1)
    moderate, _ = _hover(autopilot, intensities(3.05, 8.0)[0], 1)
    assert 0.01 < statistics.median(light) < statistics.median(moderate) < 1.0
    assert max(accels) < 19.3  # no lean changes faster than ArduPilot's ATC_ACCEL_*_MAX


def test_the_hold_flies_the_estimate_so_the_gnss_wander_is_the_hovers():
    source = PositionSource(GPS, seed=5)
    start = source.error_m  # the hold begins where the vehicle believes it is
    errors, _ = _hover("ardupilot", 0.0, 1, source)
    end = source.error_m
    moved = math.hypot(end[0] - start[0], end[1] - start[1])
    assert moved > 0.05 and errors[-1] == pytest.approx(moved, abs=0.06)  # its lag behind it


def test_the_steering_puts_the_fix_less_the_grab_offset_and_carries_it_over_the_latency():
    steer = Steering((0.1, 0.0, 0.2))
    assert steer.setpoint(0.0) is None
    for k in range(100):  # an object moving north at 0.5 m/s, fixed every 50 ms
        t = k * 0.05
        steer.on_fix(t, (0.5 * t, 1.0, 0.0))
    target = steer.setpoint(4.95 + 0.1)  # 100 ms after the last fix
    assert target is not None
    (n, e, d), (vn, _, _) = target
    assert vn == pytest.approx(0.5, abs=0.02)
    assert n == pytest.approx(0.5 * 5.05 - 0.1, abs=0.01)
    assert (e, d) == pytest.approx((1.0, -0.2))


def _steered_lag(autopilot: str, velocity_m_s: Vec3, seconds: float = 12.0) -> float:
    """The steered hover's mean lag (m) behind an object drifting at ``velocity_m_s`` in calm
    air, over the last 4 s: exact fixes at 20 Hz, 30 ms late; setpoints at 10 Hz."""
    offset = (0.2, 0.0, 0.23)
    quad = Quadcopter(
        position_m=(-0.2, 0.0, -0.23), armed=True, landed=False, gains=HOLD_GAINS[autopilot]
    )
    quad.hold_here()
    steer, drift = Steering(offset), Drift(velocity_m_s=velocity_m_s)
    fixes: list[tuple[float, Vec3]] = []
    lags: list[float] = []
    speed = math.hypot(velocity_m_s[0], velocity_m_s[1])
    for k in range(1, int(seconds / 0.002) + 1):
        quad.step(0.002)
        t = k * 0.002
        if k % 25 == 0:  # 20 Hz
            fixes.append((t, drift.at(t)))
        while fixes and fixes[0][0] + 0.03 <= t + 1e-9:
            steer.on_fix(*fixes.pop(0))
        if k % 50 == 0 and (target := steer.setpoint(t)) is not None:  # 10 Hz
            quad.steer_to(*target)
        if t > seconds - 4.0:  # how far behind, along the object's way
            want = [o - d for o, d in zip(drift.at(t), offset, strict=True)]
            behind = [w - p for w, p in zip(want, quad.position_m, strict=True)]
            lags.append((behind[0] * velocity_m_s[0] + behind[1] * velocity_m_s[1]) / speed)
    return statistics.mean(lags)


@pytest.mark.parametrize(("autopilot", "most_m"), [("ardupilot", 0.005), ("px4", 0.02)])
def test_a_steered_hover_keeps_up_with_a_drifting_object(autopilot, most_m):
    # GUIDED carries the target on between setpoints; OFFBOARD holds each, 50 ms on average
    lag = _steered_lag(autopilot, (0.3 * math.cos(0.7), 0.3 * math.sin(0.7), 0.0))
    assert abs(lag) < most_m
