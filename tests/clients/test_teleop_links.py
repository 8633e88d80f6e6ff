"""``payload-ctrl teleop`` over the links that broke it, judged by what the emulated servos did:
another gripper beating beside the arm, a relay losing 30 % of the packets, another station's
answers on the same link, and level jogs on a tilted vehicle (real processes, a real pty)."""

import math
import re
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common

from payload_ctrl.vectors import Vec3
from tests.clients.pty_terminal import PtyTerminal
from tests.clients.system import ArmSystem, OtherGripper, arm_and_another_gripper, arm_system
from tests.system.truth import REGION_TOLERANCE_M

pytestmark = pytest.mark.slow

PARK_S = 20.0
"""Long enough for the process to come up and park on a loaded machine (s)."""


def teleop(url: str, *extra: str) -> PtyTerminal:
    return PtyTerminal(
        [sys.executable, "-m", "payload_ctrl.cli", "teleop", "--mavlink", url, *extra]
    )


def take_control(term: PtyTerminal) -> None:
    term.wait_for("arm PARKED", timeout_s=PARK_S)
    term.press("c")
    term.wait_for("control 255/191", timeout_s=10.0)


@pytest.fixture
def two_grippers(tmp_path: Path) -> Iterator[tuple[ArmSystem, Callable[[], OtherGripper]]]:
    with arm_and_another_gripper(tmp_path) as both:
        yield both


def test_teleop_stays_on_its_arm_and_every_stop_reaches_it_while_another_gripper_beats(
    two_grippers,
):
    arm, start_other = two_grippers
    term = teleop(arm.pymavlink_url)
    try:
        take_control(term)  # bound to the arm, the only gripper heard so far
        other = start_other()
        term.press("++")
        term.wait_for("step 40 mm")
        arm.stop_during_moves(
            start_move=lambda: term.press("q"),
            stop=lambda: term.press(" "),
            park=lambda: term.press("p"),
        )
        assert other.to_it == []  # nothing went to the other address
        screen = term.wait_for("stop: ACCEPTED")
        assert "arm 1/50" in screen and other.heartbeats >= 5
        assert "WARNING other grippers heard, ignored: 2/50" in screen
    finally:
        assert term.close() == 0


@pytest.fixture
def lossy(tmp_path: Path) -> Iterator[ArmSystem]:
    """A relay losing 30 % of the packets each way, seeded so that commands and answers are
    lost in this run (the losses are checked at the end)."""
    with arm_system(tmp_path, loss=0.3, seed=3) as arm:
        yield arm
    lost = arm.lost
    assert lost.get("up COMMAND_LONG", 0) >= 2 and lost.get("down COMMAND_ACK", 0) >= 2, lost


JOG_REACHED_M = 0.002
"""A jog has reached the servos when the magnet is this close (m) to its point along the jog's
axis (a lost or a doubled 10 mm jog is 10 mm off)."""
ASIDE_M = JOG_REACHED_M + REGION_TOLERANCE_M
"""How far (m) the magnet may settle off the jog's axis: the servos land within their droop
band of the profile, whose way the arm approached from decides the side; the teleop's start is
the reported point, not the one the test measured."""


def reached(magnet: Vec3, goal: Vec3) -> bool:
    """The magnet stands at a y jog's ``goal``: on the axis to 2 mm, beside it to the band."""
    aside = math.hypot(magnet[0] - goal[0], magnet[2] - goal[2])
    return abs(magnet[1] - goal[1]) <= JOG_REACHED_M and aside <= ASIDE_M


def test_teleop_over_a_30_percent_lossy_link_jogs_on_and_its_stop_is_answered(lossy):
    arm = lossy
    term = teleop(arm.pymavlink_url)
    try:
        take_control(term)
        point = arm.still()
        # ten 10 mm jogs, right and back: each must reach the servos; one whose tries were all
        # lost times out on the screen and is pressed again
        timed_out = 0
        for key, dy in [("d", 0.01), ("a", -0.01)] * 5:
            goal = (point[0], point[1] + dy, point[2])
            for _ in range(4):
                term.press(key)
                deadline = time.monotonic() + 5.0
                while not reached(arm.magnet_m(), goal) and time.monotonic() < deadline:
                    time.sleep(0.05)
                if reached(arm.still(), goal):
                    break
                timed_out += 1
            else:
                raise AssertionError(
                    f"the jog to {goal} never reached the servos (at {arm.still()}):\n{term.text()}"
                )
            point = goal
        assert timed_out <= 2  # three sends of one jog all lost, or their answers: rare
        term.press(" ")
        screen = term.wait_for("stop: ACCEPTED", timeout_s=10.0)
        assert "waiting for: -" in term.wait_for("waiting for: -", timeout_s=5.0), screen
    finally:
        assert term.close() == 0


def test_another_stations_answers_do_not_send_the_waiting_jog_early(tmp_path):
    """Two ground stations on the controller's port hear each other's COMMAND_ACKs: the other
    one's refused MOVE must not end teleop's move (its waiting jog would go early, be refused
    BUSY and be lost)."""
    import socket

    with arm_system(tmp_path) as arm:
        term = teleop(arm.pymavlink_url)
        station = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        mav = common.MAVLink(None, srcSystem=254, srcComponent=190)
        try:
            take_control(term)
            term.press("++")
            term.wait_for("step 40 mm")
            start = arm.still()
            term.press("qd")  # down 40 mm (1.8 s), then 40 mm right waiting for it to end
            arm.moved_away(start, 0.003)
            move = mav.command_long_encode(1, 50, 47100, 0, 12, 0, 0, 0, 0.1, 0.0, 0.2)
            station.sendto(move.pack(mav), ("127.0.0.1", arm.port))  # DENIED: not in control
            end = arm.still(timeout_s=10.0, calm_s=1.0)
            assert math.dist(end, (start[0], 0.04, start[2] + 0.04)) < 0.003, (start, end)
            assert "waiting for: -" in term.text()
        finally:
            station.close()
            assert term.close() == 0


@pytest.mark.parametrize(
    ("lean_deg", "link"),
    [((15.0, 0.0), "direct"), ((0.0, 10.0), "vehicle")],
    ids=["roll-15-status", "pitch-10-mirror"],
)
def test_a_level_jog_on_a_tilted_vehicle_moves_the_magnet_by_its_step(tmp_path, lean_deg, link):
    """At 15 deg roll (PAYLOAD_ARM_STATUS's attitude, directly) and 10 deg pitch (the PC_ATT
    mirror, through the vehicle) one 10 mm level jog moves the magnet 10 +- 2 mm."""
    with arm_system(tmp_path, vehicle=True, sway_deg=0.0, lean_deg=lean_deg) as arm:
        url = arm.direct_url if link == "direct" else arm.pymavlink_url
        term = teleop(url)
        try:
            take_control(term)
            time.sleep(2.0)  # the vehicle's attitude reaches the arm's filter and the status
            term.press("f")
            start = arm.still()
            term.press("w")
            moved = math.dist(arm.still(calm_s=1.0), start)
            assert moved == pytest.approx(0.010, abs=0.002), f"moved {moved * 1000:.1f} mm"
            shown = re.search(r"attitude roll ([-+][\d.]+) pitch ([-+][\d.]+) deg", term.text())
            assert shown is not None, term.text()
            assert (float(shown[1]), float(shown[2])) == pytest.approx(lean_deg, abs=0.5)
            # and back: the next jog goes on from the last target, in the level frame
            term.press("s")
            assert math.dist(arm.still(calm_s=1.0), start) < 0.003
        finally:
            assert term.close() == 0
