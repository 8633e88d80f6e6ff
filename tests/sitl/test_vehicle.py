"""The simulated vehicle answers MAV_CMD_SET_MESSAGE_INTERVAL as the command defines it."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from sitl_scripts.flight import GUIDED_TIMEOUT_S
from sitl_scripts.vehicle import (
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    VehicleSim,
    answer_command,
)


def interval(msg_id: int, interval_us: float) -> mavlink2.MAVLink_command_long_message:
    return mavlink2.MAVLink_command_long_message(
        1, 1, MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, interval_us, 0, 0, 0, 0, 0
    )


def names(sim: VehicleSim, seconds: float, start: float = 0.0) -> list[str]:
    out: list[str] = []
    t = start
    while t < start + seconds:
        out += [m.get_type() for m in sim.step(t)]
        t += 0.001
    return out


def test_interval_minus_one_stops_the_attitude_stream_and_zero_restores_the_default():
    sim = VehicleSim()
    assert answer_command(sim, interval(30, -1.0)).result == MAV_RESULT_ACCEPTED
    seen = names(sim, 1.0)
    assert "ATTITUDE" not in seen and "ATTITUDE_QUATERNION" not in seen
    assert "HEARTBEAT" in seen and "LOCAL_POSITION_NED" in seen
    assert answer_command(sim, interval(31, 0.0)).result == MAV_RESULT_ACCEPTED
    assert 45 <= names(sim, 1.0, start=1.0).count("ATTITUDE") <= 55


def test_interval_minus_one_stops_the_position_stream():
    sim = VehicleSim()
    assert answer_command(sim, interval(32, -1.0)).result == MAV_RESULT_ACCEPTED
    seen = names(sim, 1.0)
    assert "LOCAL_POSITION_NED" not in seen and "ATTITUDE" in seen


@pytest.mark.parametrize(
    ("msg_id", "interval_us", "result", "attitude_hz"),
    [
        (30, 10_000.0, MAV_RESULT_ACCEPTED, 100.0),
        (30, 1_000.0, MAV_RESULT_DENIED, 50.0),  # 1 kHz: beyond what the vehicle sends
        (30, -5.0, MAV_RESULT_DENIED, 50.0),  # only -1 means stop
        (99, 10_000.0, MAV_RESULT_DENIED, 50.0),
    ],
)
def test_other_intervals(msg_id, interval_us, result, attitude_hz):
    sim = VehicleSim()
    assert answer_command(sim, interval(msg_id, interval_us)).result == result
    assert sim.attitude_hz == pytest.approx(attitude_hz)


def _target(
    x: float, y: float, z: float, vx: float = 0.0, mask: int = 0, frame: int = 1, ax: float = 0.0
):
    return mavlink2.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame, mask, x, y, z, vx, 0.0, 0.0, ax, 0.0, 0.0, 0.0, 0.0
    )


def test_a_position_targets_acceleration_is_taken_unless_its_bits_say_ignored():
    sim = VehicleSim()
    sim.handle(_target(1.0, 0.5, -1.5, ax=0.4))
    assert sim.quad.setpoint_accel_m_s2 == pytest.approx((0.4, 0.0, 0.0))
    sim.handle(_target(1.0, 0.5, -1.5, ax=0.4, mask=0b111000000))  # afx, afy, afz ignored
    assert sim.quad.setpoint_accel_m_s2 == (0.0, 0.0, 0.0)
    sim.handle(_target(1.0, 0.5, -1.5, ax=float("nan")))
    assert sim.quad.setpoint_accel_m_s2 == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_a_position_target_steers_the_hover_there_and_a_bad_one_changes_nothing(autopilot):
    from sitl_scripts.autopilot import FLAVOURS

    sim = VehicleSim(flavour=FLAVOURS[autopilot])
    home = sim.quad.setpoint_m
    for bad in (
        _target(1.0, 0.5, -1.5, frame=8),  # MAV_FRAME_BODY_NED: not taken
        _target(1.0, 0.5, -1.5, mask=0b111),  # position ignored
        _target(float("nan"), 0.5, -1.5),
    ):
        assert sim.handle(bad) == [] and sim.quad.setpoint_m == home
    sim.handle(_target(1.0, 0.5, -1.5, vx=0.2))
    t = 0.0
    while t < 12.0:
        sim.step(t)
        t += 0.01
    if autopilot == "ardupilot":  # GUIDED carries the target on at its velocity, GUID_TIMEOUT
        assert sim.quad.position_m[0] == pytest.approx(1.0 + 0.2 * GUIDED_TIMEOUT_S, abs=0.02)
    else:  # OFFBOARD holds it: the velocity, flown as feed-forward, leads on past it
        assert 1.1 < sim.quad.position_m[0] < 1.3
    assert sim.quad.position_m[1:] == pytest.approx((0.5, -1.5), abs=0.01)
    sim.set_mode(sim.flavour.land_mode)
    assert sim.quad.setpoint_velocity_m_s == (0.2, 0.0, 0.0)  # kept, but not flown:
    assert sim.quad._feed_forward() == (0.0, 0.0, 0.0)  # another setpoint took over
