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
from sitl_scripts.steering import DESCENT_WHILE_ON_M, TROUGHS_S, ZERO, OuterLoop, Steering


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
    steer = Steering((0.1, 0.0, 0.2), loop=OuterLoop(0.0, 0.0, 0.0))
    assert steer.setpoint(0.0) is None
    steer.on_fix(0.0, (0.0, 1.0, 0.0))  # no LOCAL_POSITION_NED yet: not taken
    for k in range(100):  # an object moving north at 0.5 m/s, fixed every 50 ms
        t = k * 0.05
        steer.on_position(t, (0.3, 0.0, -0.5), (0.0, 0.0, 0.0))  # a vehicle holding still
        steer.on_fix(t, (0.5 * t, 1.0, 0.0))
    target = steer.setpoint(4.95 + 0.1)  # 100 ms after the last fix
    assert target is not None
    (n, e, d), (vn, _, _), accel = target
    assert vn == pytest.approx(0.5, abs=0.02)
    assert n == pytest.approx(0.5 * 5.05 - 0.1, abs=0.01)
    assert (e, d) == pytest.approx((1.0, -0.2))
    assert accel == (0.0, 0.0, 0.0)


def test_when_the_fixes_stop_the_steering_holds_its_last_target_still():
    """A track of a few fixes at the camera's edge, carried on over seconds without one, flew a
    bench vehicle into the ground (seed 9500156); a stale track moves the target no further."""
    steer = Steering((0.1, 0.0, 0.2), loop=OuterLoop(0.0, 0.0, 0.0))
    for k in range(5):  # five fixes of an object that seems to sink at 0.4 m/s
        t = k * 0.05
        steer.on_position(t, (0.0, 0.0, -0.5), (0.0, 0.0, 0.0))
        steer.on_fix(t, (0.3, 0.0, 0.02 * k))
    last = steer.setpoint(0.2)
    assert last is not None
    stale = OuterLoop().stale_s
    for t in (0.2 + stale + 0.01, 1.5, 4.0):  # no fix since 0.2 s; the vehicle moving on
        steer.on_position(t, (0.5 * t, 0.0, -0.5), (0.5, 0.0, 0.0))
        assert steer.setpoint(t) == (last[0], (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_while_the_magnet_is_on_the_steering_descends_no_further_than_its_bound():
    """An object on the magnet sinks with the vehicle: followed freely, its height takes the
    vehicle down after its own magnet (bench vehicles met the ground); bounded, the targets stop
    ``DESCENT_WHILE_ON_M`` below where they were, and rise freely."""
    steer = Steering((0.0, 0.0, 0.2), loop=OuterLoop(0.0, 0.0, 0.0))
    steer.on_position(0.0, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0))
    steer.on_fix(0.0, (0.0, 0.0, -0.8))
    first = steer.setpoint(0.0)
    assert first is not None and first[0][2] == pytest.approx(-1.0)
    steer.bound_descent(True)
    for k in range(1, 40):  # the object seems to sink 2 cm a fix, the vehicle following
        t = k * 0.05
        steer.on_position(t, (0.0, 0.0, -1.0 + 0.02 * k), (0.0, 0.0, 0.4))
        steer.on_fix(t, (0.0, 0.0, -0.8 + 0.02 * k))
        target = steer.setpoint(t)
        bound = -1.0 + DESCENT_WHILE_ON_M
        assert target is not None and target[0][2] <= bound + 1e-9
        if target[0][2] >= bound - 1e-9:
            assert target[1][2] <= 0.0, "no downward velocity at the bound"
    steer.bound_descent(False)
    freed = steer.setpoint(t)
    assert freed is not None and freed[0][2] > -1.0 + DESCENT_WHILE_ON_M + 0.1


def test_while_the_magnet_is_on_the_steering_still_follows_a_heave_down_to_its_troughs():
    """A deck's object the vehicle followed 0.4 m up and down before the magnet came on at a
    crest: while the magnet is on the targets follow the next trough down (the object out of the
    arm's room otherwise) to ``DESCENT_WHILE_ON_M`` below the lowest target made before."""
    steer = Steering((0.0, 0.0, 0.2), loop=OuterLoop(0.0, 0.0, 0.0))

    def heave(t: float) -> float:
        return -0.8 - 0.2 * math.cos(2.0 * math.pi * t / 4.0)  # the object (m, down), 4 s

    def follow(steps: range) -> float:
        """The lowest target (m, down) over ``steps`` fixes at 20 Hz, the vehicle on its target."""
        lowest = -math.inf
        for k in steps:
            t = k * 0.05
            steer.on_position(t, (0.0, 0.0, heave(t) - 0.2), (0.0, 0.0, 0.0))
            steer.on_fix(t, (0.0, 0.0, heave(t)))
            target = steer.setpoint(t)
            assert target is not None
            lowest = max(lowest, target[0][2])
        return lowest

    lowest = follow(range(0, 81))  # a whole period
    steer.bound_descent(True)  # at a crest
    deepest = follow(range(81, 121))  # half a period: down to the trough
    assert deepest == pytest.approx(lowest, abs=0.02), "the trough followed"
    assert deepest <= lowest + DESCENT_WHILE_ON_M


def test_a_low_target_long_before_the_magnet_came_on_does_not_lift_the_bound():
    """One target 1 m lower at the start (a fix at the camera's edge), then a still hover for
    longer than ``TROUGHS_S``: the bound is taken from the recent targets, not that one."""
    steer = Steering((0.0, 0.0, 0.2), loop=OuterLoop(0.0, 0.0, 0.0))
    steer.on_position(0.0, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0))
    steer.on_fix(0.0, (0.0, 0.0, 0.2))  # the object seemingly 1 m lower
    assert steer.setpoint(0.0) is not None
    t = 0.0
    while t < TROUGHS_S + 2.0:
        t += 0.05
        steer.on_position(t, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0))
        steer.on_fix(t, (0.0, 0.0, -0.8))
        assert steer.setpoint(t) is not None
    steer.bound_descent(True)
    for _ in range(20):  # the object seems to sink with the vehicle, 5 cm a fix
        t += 0.05
        steer.on_position(t, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0))
        steer.on_fix(t, (0.0, 0.0, -0.8 + 0.05 * (t - TROUGHS_S - 2.0) / 0.05))
        target = steer.setpoint(t)
        assert target is not None and target[0][2] <= -1.0 + DESCENT_WHILE_ON_M + 1e-6


def test_an_object_sinking_with_the_vehicle_under_the_bound_asks_no_push_down():
    """The magnet on and the object hanging on it, seen to sink as the vehicle does: the target
    stays at the bound, and the outer loop's rate term, on the bound velocity, pushes no lower
    (on the object's, it drove a PX4 hover into the ground)."""
    steer = Steering((0.0, 0.0, 0.2))
    t, down = 0.0, -1.0
    while t < 3.0:  # a still hover over a still object, the outer loop taken over
        t += 0.02
        steer.on_position(t, (0.0, 0.0, down), (0.0, 0.0, 0.0))
        steer.on_fix(t, (0.0, 0.0, down + 0.2))
        assert steer.setpoint(t) is not None
    steer.bound_descent(True)
    for _ in range(50):  # the vehicle and the object on its magnet sink at 0.3 m/s
        t += 0.02
        down += 0.3 * 0.02
        steer.on_position(t, (0.0, 0.0, down), (0.0, 0.0, 0.3))
        steer.on_fix(t, (0.0, 0.0, down + 0.2))
        target = steer.setpoint(t)
        assert target is not None
        (_, _, z), (_, _, vz), (_, _, az) = target
        if down > -1.0 + DESCENT_WHILE_ON_M:  # past the bound
            assert z <= -1.0 + DESCENT_WHILE_ON_M + 1e-3 and vz <= 0.0
            assert az < 0.0, "up, back to the bound"


def test_the_outer_loop_pushes_toward_the_grab_pose_within_its_limits():
    loop = OuterLoop(p=20.0, d=8.0, i=10.0, accel_max_m_s2=2.0, filter_hz=0.0)
    steer = Steering((0.0, 0.0, 0.2), loop=loop)
    for k in range(20):  # the object 5 cm north of where the arm wants it, the vehicle still
        t = k * 0.05
        steer.on_position(t, (0.0, 0.0, -0.2), (0.0, 0.0, 0.0))
        steer.on_fix(t, (0.05, 0.0, 0.0))
        target = steer.setpoint(t)
    assert target is not None
    accel = target[2]
    assert 20.0 * 0.05 < accel[0] < 2.0 and accel[1:] == pytest.approx((0.0, 0.0))
    steer.on_position(1.0, (0.0, 0.0, -0.2), (0.5, 0.0, 0.0))  # now closing in at 0.5 m/s:
    steer.on_fix(1.0, (0.05, 0.0, 0.0))
    target = steer.setpoint(1.0)
    assert target is not None and target[2][0] < 0.0  # braked by the rate term
    for fix, most in (((0.15, 0.2, 0.0), 2.0), ((3.0, 4.0, 0.0), 0.0)):  # 0.25 m off; 5 m off
        off = Steering((0.0, 0.0, 0.2), loop=loop)
        off.on_position(0.0, (0.0, 0.0, -0.2), (0.0, 0.0, 0.0))
        off.on_fix(0.0, fix)
        target = off.setpoint(0.0)  # at the limit; none over the approach (the autopilot's)
        assert target is not None and math.hypot(*target[2][:2]) == pytest.approx(most)


def test_the_outer_loop_holds_on_past_its_range_once_engaged_and_takes_a_bounded_error():
    loop = OuterLoop(p=12.0, d=0.0, i=0.0, filter_hz=0.0)
    steer = Steering((0.0, 0.0, 0.2), loop=loop)
    steer.on_position(0.0, (0.0, 0.0, -0.2), ZERO)
    steer.on_fix(0.0, (0.6, 0.0, 0.0))  # 0.6 m off: the approach, the autopilot's
    assert (target := steer.setpoint(0.0)) is not None and target[2] == ZERO
    for k in range(1, 40):  # the vehicle arrives: engaged
        steer.on_position(k * 0.05, (0.55, 0.0, -0.2), ZERO)
        steer.on_fix(k * 0.05, (0.6, 0.0, 0.0))
    assert (target := steer.setpoint(2.0)) is not None and target[2][0] > 0.0
    gust = Steering((0.0, 0.0, 0.2), loop=loop)
    gust._engaged = True  # a gust pushes it 0.6 m off after it was there: pushed back
    gust.on_position(0.0, (0.0, 0.0, -0.2), ZERO)
    gust.on_fix(0.0, (0.6, 0.0, 0.0))
    assert (target := gust.setpoint(0.0)) is not None
    assert target[2][0] == pytest.approx(12.0 * loop.error_max_m)  # P on at most 0.1 m


def _steered_hover(
    autopilot: str,
    velocity_m_s: Vec3,
    loop: OuterLoop,
    source: PositionSource | None = None,
    seconds: float = 12.0,
    wind: Wind | None = None,
) -> tuple[list[float], list[float]]:
    """A steered hover over an object drifting at ``velocity_m_s`` (in calm air unless
    ``wind``), over its last 4 s: (how far behind along the object's way, how far from the grab
    pose) (m). Exact fixes at 20 Hz, 30 ms late, made with the estimate; LOCAL_POSITION_NED at
    30 Hz, setpoints 50 Hz."""
    offset = (0.2, 0.0, 0.23)
    quad = Quadcopter(
        position_m=(-0.2, 0.0, -0.23),
        armed=True,
        landed=False,
        gains=HOLD_GAINS[autopilot],
        source=source,
        wind=wind or Wind(),
    )
    quad.hold_here()
    steer, drift = Steering(offset, loop=loop), Drift(velocity_m_s=velocity_m_s)
    fixes: list[tuple[float, Vec3]] = []
    behind, apart = [], []
    speed = math.hypot(velocity_m_s[0], velocity_m_s[1]) or 1.0
    for k in range(1, int(seconds / 0.002) + 1):
        quad.step(0.002)
        t = k * 0.002
        est, true = quad.estimate_m, quad.position_m
        if k % 17 == 0:  # 30 Hz
            steer.on_position(t, est, quad.velocity_m_s)
        if k % 25 == 0:  # 20 Hz, in LOCAL_NED through the estimate
            o = drift.at(t)
            fixes.append((t, (est[0] + o[0] - true[0], est[1] + o[1] - true[1], o[2])))
        while fixes and fixes[0][0] + 0.03 <= t + 1e-9:
            steer.on_fix(*fixes.pop(0))
        if k % 10 == 0 and (target := steer.setpoint(t)) is not None:  # 50 Hz
            quad.steer_to(*target)
        if t > seconds - 4.0:
            want = [o - d for o, d in zip(drift.at(t), offset, strict=True)]
            gap = [w - p for w, p in zip(want, true, strict=True)]
            behind.append((gap[0] * velocity_m_s[0] + gap[1] * velocity_m_s[1]) / speed)
            apart.append(math.hypot(gap[0], gap[1]))
    return behind, apart


@pytest.mark.parametrize(("autopilot", "most_m"), [("ardupilot", 0.005), ("px4", 0.01)])
@pytest.mark.parametrize("loop", [OuterLoop(0.0, 0.0, 0.0), OuterLoop()], ids=["bare", "loop"])
def test_a_steered_hover_keeps_up_with_a_drifting_object(autopilot, most_m, loop):
    # GUIDED carries the target on between setpoints; OFFBOARD holds each, 10 ms on average
    velocity = (0.3 * math.cos(0.7), 0.3 * math.sin(0.7), 0.0)
    behind, _ = _steered_hover(autopilot, velocity, loop)
    assert abs(statistics.mean(behind)) < most_m


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_a_gnss_wander_moves_the_fixes_not_the_steered_hover(autopilot):
    # the fixes in LOCAL_NED move at the estimate's few cm/s; the object's velocity is not that
    _, apart = _steered_hover(autopilot, ZERO, OuterLoop(), PositionSource(GPS, seed=3))
    assert max(apart) < 0.01


@pytest.mark.parametrize(("autopilot", "after_100ms"), [("ardupilot", 0.5), ("px4", 1.0)])
def test_a_steered_acceleration_is_flown_through_ardupilots_jerk_limit(autopilot, after_100ms):
    quad = Quadcopter(
        position_m=(0.0, 0.0, -1.0), armed=True, landed=False, gains=HOLD_GAINS[autopilot]
    )
    quad.steer_to((0.0, 0.0, -1.0), ZERO, (0.6, 0.8, 0.0))  # 1 m/s^2
    for _ in range(50):
        quad.step(0.002)
    flown = quad._accel_feed_forward(0.0)  # PSC_JERK_XY 5 m/s^3 on ArduPilot; PX4 as it came
    assert math.hypot(*flown[:2]) == pytest.approx(after_100ms, abs=0.02) and flown[2] == 0.0
    assert flown[1] / flown[0] == pytest.approx(0.8 / 0.6)
    quad.hold_here()  # another setpoint: the acceleration is no longer flown
    for _ in range(200):
        quad.step(0.002)
    assert quad._accel_feed_forward(0.0) == pytest.approx([0.0, 0.0, 0.0])


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_the_outer_loop_holds_the_hover_in_moderate_turbulence(autopilot):
    def median_apart(loop: OuterLoop, seed: int) -> float:
        wind = Wind((4.0, 0.0, 0.0), intensities(3.05, 8.0)[0], 3.05, seed=seed)
        return statistics.median(_steered_hover(autopilot, ZERO, loop, wind=wind)[1])

    for seed in (1, 2):  # 4 m/s, sigma_u 1.57 m/s: the defaults hold 10-30 cm off
        bare, held = median_apart(OuterLoop(0.0, 0.0, 0.0), seed), median_apart(OuterLoop(), seed)
        assert held < 0.05 and held < bare / 2
