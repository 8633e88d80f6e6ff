"""The simulated vehicle's mission protocol and its two autopilot flavours, in simulated time."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from payload_ctrl.kinematics.choice import choose_solution, feasible_batch
from sitl_scripts.autopilot import ARDUPILOT, DO_GRIPPER, PX4, Flavour
from sitl_scripts.flight import Quadcopter, Wind
from sitl_scripts.mission_plan import (
    GRAB_POINT_M,
    PlanItem,
    capture_plan,
    grab_position,
    item_messages,
    wpl_text,
)
from sitl_scripts.mission_protocol import (
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_DENIED,
    MAV_MISSION_ERROR,
    MAV_MISSION_OPERATION_CANCELLED,
    MAV_MISSION_UNSUPPORTED,
)
from sitl_scripts.vehicle import VehicleSim
from tests.settings import controller_settings

GCS = mavlink2.MAVLink(None, 255, 190)
ARM = mavlink2.MAVLink(None, 1, 50)
MAV_CMD_PAYLOAD_MOVE = 47100


def wire(msg: Any, mav: mavlink2.MAVLink = GCS) -> Any:
    """``msg`` as the vehicle receives it (packed and decoded, with its source ids)."""
    return mav.decode(bytearray(msg.pack(mav)))


def send(sim: VehicleSim, msg: Any, mav: mavlink2.MAVLink = GCS) -> list[Any]:
    return sim.handle(wire(msg, mav))


def upload(sim: VehicleSim, items: list[PlanItem], lose: frozenset[int] = frozenset()) -> list[Any]:
    """Upload like a ground station; items in ``lose`` are lost once (the vehicle re-asks)."""
    msgs = item_messages(items, (1, 1))
    lost: set[int] = set()
    out = send(sim, mavlink2.MAVLink_mission_count_message(1, 1, len(msgs), 0))
    t = sim.now
    while out and out[0].get_type() == "MISSION_REQUEST_INT":
        seq = out[0].seq
        if seq in lose and seq not in lost:
            lost.add(seq)
            t += 0.6  # nothing arrives: the vehicle re-sends its request
            out = [m for m in sim.step(t) if m.get_type() == "MISSION_REQUEST_INT"]
            continue
        out = send(sim, msgs[seq])
    return out


def plan(flavour: Flavour) -> list[PlanItem]:
    return capture_plan(flavour, (4.0, 1.5, 0.0), (0.0, 4.0, 0.0)).items


def fly(sim: VehicleSim, seconds: float, ack_gripper: bool = True) -> list[Any]:
    """Step ``seconds``; every COMMAND_LONG the vehicle emits is answered ACCEPTED by the arm."""
    seen: list[Any] = []
    t = sim.now
    end = t + seconds
    while t < end:
        t = round(t + 0.02, 6)
        for msg in sim.step(t):
            seen.append(msg)
            if msg.get_type() == "COMMAND_LONG" and ack_gripper:
                ack = mavlink2.MAVLink_command_ack_message(msg.command, 0, 100, 0, 1, 1)
                send(sim, ack, ARM)
    return seen


def calm(flavour: Flavour) -> VehicleSim:
    return VehicleSim(flavour=flavour, airborne=False, wind=Wind())


def start(sim: VehicleSim) -> None:
    assert send(sim, mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    ack = send(sim, mavlink2.MAVLink_command_long_message(1, 1, 300, 0, 0, 0, 0, 0, 0, 0, 0))
    assert ack[0].result == 0


@pytest.mark.parametrize("flavour", [ARDUPILOT, PX4], ids=lambda f: f.name)
def test_an_upload_with_lost_items_is_re_requested_and_downloads_the_same(flavour):
    sim = calm(flavour)
    items = plan(flavour)
    out = upload(sim, items, lose=frozenset({0, 3}))
    assert [(m.get_type(), m.type) for m in out] == [("MISSION_ACK", MAV_MISSION_ACCEPTED)]
    assert sim.mission.counters["resent_requests"] == 2
    count = send(sim, mavlink2.MAVLink_mission_request_list_message(1, 1, 0))
    assert count[0].count == len(items)
    for seq, want in enumerate(items):
        got = send(sim, mavlink2.MAVLink_mission_request_int_message(1, 1, seq, 0))[0]
        assert (got.command, got.x, got.y) == (want.command, want.x, want.y)
        assert got.z == pytest.approx(want.z, abs=1e-6)


def test_a_repeated_last_item_gets_the_ack_again_and_a_silent_client_is_cancelled():
    sim = calm(PX4)
    items = plan(PX4)
    msgs = item_messages(items, (1, 1))
    assert upload(sim, items)[0].type == MAV_MISSION_ACCEPTED
    again = send(sim, msgs[-1])  # the client did not get the ACK and repeats the last item
    assert [(m.get_type(), m.type) for m in again] == [("MISSION_ACK", MAV_MISSION_ACCEPTED)]
    send(sim, mavlink2.MAVLink_mission_count_message(1, 1, 3, 0))
    acks = [m for m in fly(sim, 6.0) if m.get_type() == "MISSION_ACK"]
    assert [a.type for a in acks] == [MAV_MISSION_OPERATION_CANCELLED]
    assert len(sim.mission.items) == len(items), "a cancelled upload changes nothing"


def test_one_upload_at_a_time_another_sender_is_denied_and_changes_nothing():
    sim = calm(PX4)
    items = plan(PX4)
    msgs = item_messages(items, (1, 1))
    other = mavlink2.MAVLink(None, 254, 190)
    assert upload(sim, items[:3])[0].type == MAV_MISSION_ACCEPTED
    first = send(sim, mavlink2.MAVLink_mission_count_message(1, 1, len(msgs), 0))
    assert first[0].get_type() == "MISSION_REQUEST_INT"

    def answers(msg: Any, mav: mavlink2.MAVLink = GCS) -> list[tuple[str, int]]:
        return [(m.get_type(), getattr(m, "type", -1)) for m in send(sim, msg, mav)]

    denied = ("MISSION_ACK", MAV_MISSION_DENIED)
    assert answers(mavlink2.MAVLink_mission_count_message(1, 1, 1, 0), other) == [denied]
    assert answers(msgs[0], other) == [denied]
    assert answers(mavlink2.MAVLink_mission_clear_all_message(1, 1, 0), other) == [
        denied,
        ("MISSION_ACK", MAV_MISSION_ERROR),
    ]
    assert answers(mavlink2.MAVLink_mission_request_list_message(1, 1, 0), other) == [denied]
    assert answers(mavlink2.MAVLink_mission_write_partial_list_message(1, 1, 0, 0, 0)) == [denied]
    assert len(sim.mission.items) == 3, "nothing the other sender sent was taken"
    out = send(sim, msgs[0])  # the first sender goes on where it was
    while out and out[0].get_type() == "MISSION_REQUEST_INT":
        out = send(sim, msgs[out[0].seq])
    assert [(m.get_type(), m.type) for m in out] == [("MISSION_ACK", MAV_MISSION_ACCEPTED)]
    assert len(sim.mission.items) == len(items)
    after = answers(mavlink2.MAVLink_mission_count_message(1, 1, 0, 0), other)
    assert after == [("MISSION_ACK", MAV_MISSION_ACCEPTED)], "free again: the other may clear"


def test_a_partial_write_replaces_only_its_items_and_a_range_outside_is_refused():
    sim = calm(ARDUPILOT)
    items = plan(ARDUPILOT)
    assert upload(sim, items)[0].type == MAV_MISSION_ACCEPTED
    lower = items[3]._replace(z=0.25)  # the grab waypoint a little lower
    msgs = item_messages([*items[:3], lower], (1, 1))
    asked = send(sim, mavlink2.MAVLink_mission_write_partial_list_message(1, 1, 3, 3, 0))
    assert [(m.get_type(), m.seq) for m in asked] == [("MISSION_REQUEST_INT", 3)]
    acks = send(sim, msgs[3])
    assert [(m.get_type(), m.type) for m in acks] == [("MISSION_ACK", MAV_MISSION_ACCEPTED)]
    stored = sim.mission.items
    assert len(stored) == len(items)
    assert stored[3].z == pytest.approx(0.25)
    assert [(i.command, i.x, i.y, i.z) for i in stored[:3] + stored[4:]] == [
        (i.command, i.x, i.y, pytest.approx(i.z)) for i in items[:3] + items[4:]
    ]
    bad = send(sim, mavlink2.MAVLink_mission_write_partial_list_message(1, 1, 5, 30, 0))
    assert [(m.get_type(), m.type) for m in bad] == [("MISSION_ACK", MAV_MISSION_ERROR)]
    assert len(sim.mission.items) == len(items)


def test_a_partial_write_in_flight_leaves_the_mission_at_its_item():
    sim = calm(ARDUPILOT)
    items = plan(ARDUPILOT)
    upload(sim, items)
    start(sim)
    fly(sim, 8.0)
    at = sim.runner.current
    assert at >= 2, "the mission is under way"
    last = len(items) - 1
    msgs = item_messages([*items[:last], items[last]._replace(z=0.5)], (1, 1))
    send(sim, mavlink2.MAVLink_mission_write_partial_list_message(1, 1, last, last, 0))
    acks = send(sim, msgs[last])
    assert [(m.get_type(), m.type) for m in acks] == [("MISSION_ACK", MAV_MISSION_ACCEPTED)]
    assert sim.runner.current == at and sim.runner.current == at
    count = send(sim, mavlink2.MAVLink_mission_request_list_message(1, 1, 0))
    assert count[0].count == len(items)
    current = send(sim, mavlink2.MAVLink_mission_request_int_message(1, 1, at, 0))[0]
    assert current.current == 1, "a download marks the item the vehicle flies"


@pytest.mark.parametrize("flavour", [ARDUPILOT, PX4], ids=lambda f: f.name)
def test_the_dialects_payload_commands_are_refused_in_a_mission(flavour):
    sim = calm(flavour)
    items = plan(flavour)
    items[2] = PlanItem(2, MAV_CMD_PAYLOAD_MOVE, (20.0, 1.0, 0.0, 0.0), 0, 0, 0.3)
    out = upload(sim, items)
    assert [(m.get_type(), m.type) for m in out] == [("MISSION_ACK", MAV_MISSION_UNSUPPORTED)]
    assert sim.mission.items == []


def test_clear_and_set_current():
    sim = calm(PX4)
    upload(sim, plan(PX4))
    current = send(sim, mavlink2.MAVLink_mission_set_current_message(1, 1, 4))
    assert [(m.get_type(), m.seq) for m in current] == [("MISSION_CURRENT", 4)]
    assert (
        send(sim, mavlink2.MAVLink_mission_set_current_message(1, 1, 99))[0].get_type()
        == "STATUSTEXT"
    )
    assert sim.runner.current == 4
    ack = send(sim, mavlink2.MAVLink_mission_clear_all_message(1, 1, 0))
    assert ack[0].type == MAV_MISSION_ACCEPTED and sim.mission.items == []


def test_mission_start_without_a_mission_or_disarmed_fails():
    sim = calm(ARDUPILOT)
    cmd = mavlink2.MAVLink_command_long_message(1, 1, 300, 0, 0, 0, 0, 0, 0, 0, 0)
    assert send(sim, cmd)[0].result == 4
    upload(sim, plan(ARDUPILOT))
    assert send(sim, cmd)[0].result == 4  # not armed


def test_px4_sends_do_gripper_to_the_components_and_waits_for_the_accepted_ack():
    sim = calm(PX4)
    items = plan(PX4)
    upload(sim, items)
    start(sim)
    seen = fly(sim, 40.0)
    forwarded = [m for m in seen if m.get_type() == "COMMAND_LONG"]
    assert [(m.command, m.target_component, m.param2) for m in forwarded] == [
        (DO_GRIPPER, 0, 1.0),
        (DO_GRIPPER, 0, 0.0),
    ]
    reached = [m.seq for m in seen if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == list(range(len(items)))
    assert sim.quad.landed and not sim.quad.armed


def test_px4_holds_the_mission_at_a_gripper_item_until_its_timeout_when_nobody_acks():
    sim = calm(PX4)
    sim.runner.payload_timeout_s = 3.0
    items = plan(PX4)
    grab = next(i for i, it in enumerate(items) if it.command == DO_GRIPPER)
    upload(sim, items)
    start(sim)
    seen = fly(sim, 40.0, ack_gripper=False)
    forwarded_at = next(i for i, m in enumerate(seen) if m.get_type() == "COMMAND_LONG")
    reached_at = next(
        i for i, m in enumerate(seen) if m.get_type() == "MISSION_ITEM_REACHED" and m.seq == grab
    )
    steps = sum(1 for m in seen[forwarded_at:reached_at] if m.get_type() == "ATTITUDE")
    assert steps / sim.attitude_hz == pytest.approx(3.0, abs=0.1)


def test_ardupilot_keeps_do_gripper_to_itself_and_holds_in_nav_script_time():
    """Nobody ends the NAV_SCRIPT_TIME holds: each lasts its timeout, the vehicle in place."""
    sim = calm(ARDUPILOT)
    capture = capture_plan(ARDUPILOT, (4.0, 1.5, 0.0), (0.0, 4.0, 0.0))
    upload(sim, capture.items)
    start(sim)
    seen: list[Any] = []
    current_since: dict[int, float] = {}
    where: dict[int, list[tuple[float, float, float]]] = {}
    t = sim.now
    end = t + 60.0
    while t < end:
        t = round(t + 0.02, 6)
        seen += sim.step(t)
        current_since.setdefault(sim.runner.current, t)
        where.setdefault(sim.runner.current, []).append(sim.quad.position_m)
    assert not [m for m in seen if m.get_type() == "COMMAND_LONG"]
    texts = [m.text for m in seen if m.get_type() == "STATUSTEXT"]
    assert "mission complete" in texts
    assert sim.quad.landed
    for seq in (capture.grab_seq, capture.release_seq):
        held_s = current_since[seq + 1] - current_since[seq]
        assert held_s == pytest.approx(capture.items[seq].params[1], abs=0.1)
        track = where[seq][100:]  # after 2 s: the vehicle settles onto its target first
        assert max(math.dist(p, track[-1]) for p in track) < 0.03, "held in place (calm air)"


def test_the_quadcopter_tilts_into_its_acceleration_and_settles_on_its_setpoint():
    quad = Quadcopter(armed=True, landed=False, position_m=(0.0, 0.0, -3.0))
    quad.setpoint_m = (5.0, 0.0, -3.0)
    for _ in range(30):  # the lean comes through the autopilot's shaping: not in one step
        quad.step(0.01)
    assert quad.pitch_rad < -math.radians(3)  # nose down to accelerate north
    for _ in range(1500):
        quad.step(0.01)
    assert quad.distance_to((5.0, 0.0, -3.0)) < 0.02


def test_gusts_are_seeded_and_push_the_hover_about():
    def hover(seed: int) -> list[tuple[float, float, float]]:
        quad = Quadcopter(
            armed=True,
            landed=False,
            position_m=(0.0, 0.0, -2.0),
            wind=Wind((1.0, 0.0, 0.0), 1.0, seed=seed),
        )
        quad.hold_here()
        track = []
        for _ in range(1000):
            quad.step(0.01)
            track.append(quad.position_m)
        return track

    assert hover(3) == hover(3)
    assert hover(3) != hover(4)
    worst = max(math.hypot(p[0], p[1]) for p in hover(3))
    assert 0.02 < worst < 1.0


def test_the_wpl_file_has_one_line_per_item():
    text = wpl_text(plan(ARDUPILOT))
    lines = text.splitlines()
    assert lines[0] == "QGC WPL 110"
    assert len(lines) == len(plan(ARDUPILOT)) + 1
    assert all(len(line.split("\t")) == 12 for line in lines[1:])


def _taken(points: np.ndarray) -> np.ndarray:
    s = controller_settings()
    return np.asarray(feasible_batch(s.arm, s.region, points).any(axis=1))


def _ball(centre: tuple[float, float, float], radius_m: float, n: int = 4000) -> np.ndarray:
    d = np.random.default_rng(5).normal(size=(n, 3))
    d *= radius_m / np.linalg.norm(d, axis=1)[:, None]
    ball: np.ndarray = np.asarray(centre, dtype=float) + d
    return ball


def test_the_grab_point_has_40_mm_of_room_for_the_hover_wander():
    assert _taken(_ball(GRAB_POINT_M, 0.040)).all()
    s = controller_settings()
    chosen = choose_solution(s.arm, s.region, GRAB_POINT_M).solution
    assert chosen is not None and chosen.phi_c_rad < math.radians(12.0)  # magnet nearly down
    assert not _taken(_ball((0.10, 0.0, 0.28), 0.015)).all()  # the point straight ahead


def test_the_grab_waypoint_puts_the_object_at_the_grab_point_for_the_heading():
    heading = 0.3
    north, east = grab_position((2.0, 1.0, 0.0), heading)
    d = (2.0 - north, 1.0 - east)  # object from the vehicle, NED
    c, s_ = math.cos(heading), math.sin(heading)
    fwd, right = c * d[0] + s_ * d[1], -s_ * d[0] + c * d[1]
    assert (fwd, right) == pytest.approx(GRAB_POINT_M[:2], abs=1e-12)
