"""The compiled firmware core against what a real board meets: a servo that answers late, one
that restarts between two polls, one set to Status Return Level 0 by another tool, an alarm
Shutdown that outlives its cause, a magnet whose belief and state differ, the EPM's own duty
limiter, a burst that overflows the transmit path; and two rules a one-line bug once broke
unseen (a reset in the middle of a magnet change, a servo short of its goal)."""

from __future__ import annotations

import pytest

from mcu_emulator.ax12 import Addr
from mcu_emulator.board import BoardModel
from mcu_emulator.firmware import FirmwareConfig
from payload_ctrl.board.framing import encode
from payload_ctrl.board.protocol import (
    ArmCommand,
    MagnetCommand,
    MagnetOp,
    MagnetReport,
    Ping,
    StatusBits,
)
from payload_ctrl.board.reports import StatusReport
from tests.emulator.sim import SimCompanion

CONFIG = FirmwareConfig.for_arm()
PARK = CONFIG.park_ticks
AWAY = (600, 700, 300)
BAND = CONFIG.arrive_ticks


def parked(**kwargs: object) -> SimCompanion:
    sim = SimCompanion(BoardModel(start_ticks=PARK, **kwargs))  # type: ignore[arg-type]
    sim.run(0.1)
    return sim


def horns(sim: SimCompanion) -> list[float]:
    return [s.position for s in sim.board.servos]


def near(ticks: list[float], goals: tuple[int, int, int], band: float = BAND) -> bool:
    return all(abs(t - g) <= band for t, g in zip(ticks, goals, strict=True))


# ---------------------------------------------------------------- servos set up late or again


def test_a_servo_that_answers_after_the_boot_park_is_parked_before_parking_clears():
    """The 12 V rail comes up after the 3.3 V one: servo 3 answers 0.5 s after the reset."""
    sim = SimCompanion(BoardModel(start_ticks=(512, 512, 512)))
    sim.board.servos[2].silent = True
    sim.run(0.5)
    sim.board.servos[2].silent = False
    seen = sim.statuses(3.0)
    assert sim.board.servos[2].get(Addr.GOAL_POSITION, 2) == PARK[2]
    assert near(horns(sim), PARK)
    cleared = [st for _, st in seen if not st.flags & StatusBits.PARKING]
    assert cleared, "the boot park never ended"
    first = cleared[0].servos
    assert near([s.position_ticks for s in first], PARK), "PARKING cleared away from the park"


def test_a_servo_that_restarts_between_two_polls_is_set_up_again_and_driven():
    """A dip of the servos' 12 V: servo 2's RAM is back to its defaults (Torque Enable 0), its
    poll READ still succeeds."""
    sim = parked()
    sim.board.servos[1].power_cycle()
    assert sim.board.servos[1].get(Addr.TORQUE_ENABLE) == 0
    sim.run(0.1)  # each servo's Torque Enable is read every third poll (60 ms)
    assert sim.board.servos[1].get(Addr.TORQUE_ENABLE) == 1
    sim.send(ArmCommand(1, AWAY, (0, 0, 0)))
    sim.run(2.5)
    assert near(horns(sim), AWAY), horns(sim)


def test_a_restarted_servo_gets_its_torque_limit_and_goal_back_without_a_new_command():
    sim = parked()
    sim.send(ArmCommand(1, AWAY, (0, 0, 0)))
    sim.run(0.3)  # on the way
    sim.board.servos[0].power_cycle()  # its goal is now where the horn stands
    sim.run(3.0)
    assert near(horns(sim), AWAY), horns(sim)


@pytest.mark.parametrize("when", ["before the boot", "while running"])
def test_a_servo_set_to_status_return_level_0_is_found_and_set_back_to_2(when):
    """Another tool set servo 3's Status Return Level to 0: it answers PING only."""
    board = BoardModel(start_ticks=PARK)
    sim = SimCompanion(board)
    if when == "before the boot":
        board.servos[2].table[Addr.STATUS_RETURN_LEVEL] = 0
    else:
        sim.run(0.1)
        board.servos[2].table[Addr.STATUS_RETURN_LEVEL] = 0
    sim.run(0.3)
    assert board.servos[2].get(Addr.STATUS_RETURN_LEVEL) == 2
    status = sim.last_status()
    assert not status.flags & StatusBits.SERVO_TIMEOUT
    assert status.servos[2].position_ticks == round(board.servos[2].position)
    assert board.servos[2].get(Addr.TORQUE_ENABLE) == 1


# ---------------------------------------------------------------- alarm Shutdown


def test_an_alarm_shutdown_that_outlives_its_cause_is_reported_in_every_status():
    sim = parked()
    sim.board.servos[2].overload = True  # its Shutdown drops Torque Limit to 0
    sim.run(0.1)
    sim.board.servos[2].overload = False  # the error bit clears; the Shutdown stays
    seen = sim.statuses(0.3)
    assert sim.board.servos[2].get(Addr.TORQUE_LIMIT, 2) == 0
    assert seen and all(st.flags & StatusBits.SERVO_SHUTDOWN for _, st in seen)
    assert all(st.servos[2].error == 0 for _, st in seen[1:])  # what hid it before
    sim.board.servos[2].power_cycle()  # only its power recovers it
    sim.run(0.2)
    assert not sim.last_status().flags & StatusBits.SERVO_SHUTDOWN
    assert sim.board.servos[2].get(Addr.TORQUE_LIMIT, 2) == 1023
    assert sim.board.servos[2].get(Addr.TORQUE_ENABLE) == 1


# ---------------------------------------------------------------- the magnet


def settled(sim: SimCompanion, seq: int, op: MagnetOp) -> None:
    sim.send(MagnetCommand(seq, op))
    sim.run(2.0)


def test_a_grab_when_the_board_believes_on_pulses_again():
    """The EPM's button (or its own limiter) left it off while the board believes ON: only a
    pulse re-asserts it."""
    sim = parked()
    settled(sim, 1, MagnetOp.GRAB)
    assert sim.last_status().magnet == MagnetReport.ON and sim.board.epm.holding
    sim.board.epm.state = MagnetReport.OFF  # its button
    sim.send(MagnetCommand(2, MagnetOp.GRAB))
    sim.run(1.5)
    assert sim.board.epm.cycles == 2
    assert sim.board.epm.holding
    assert sim.last_status().magnet == MagnetReport.ON and sim.last_status().last_seq == 2


def test_grabs_and_releases_faster_than_the_epm_allows_wait_and_none_is_ignored():
    """Every action 2 s after the last: past the EPM's duty budget after a grab and a release.
    The board holds an action back (MAGNET_PENDING) until the EPM would take it (a later one
    replaces it meanwhile), so the EPM never ignores a pulse and belief and magnet agree."""
    sim = parked()
    ops = [MagnetOp.GRAB, MagnetOp.RELEASE] * 4
    pending_seen = False
    for seq, op in enumerate(ops, start=1):
        sim.send(MagnetCommand(seq, op))
        pending_seen |= any(st.flags & StatusBits.MAGNET_PENDING for _, st in sim.statuses(2.0))
    assert pending_seen
    sim.run(12.0)  # the last one fires once the budget is back
    epm = sim.board.epm
    assert epm.ignored_s == 0.0, "the EPM ignored a pulse"
    assert 2 <= epm.cycles < len(ops)
    assert sim.last_status().magnet == MagnetReport.OFF and not epm.holding
    assert not sim.last_status().flags & StatusBits.MAGNET_PENDING


@pytest.mark.parametrize("kind", ["native", "model"])
def test_a_magnet_action_waiting_for_the_budget_outlives_a_move_that_keeps_the_magnet(kind):
    """A grab right after a grab and a release waits for the EPM's budget; the ARM_COMMANDs a
    hold or an intercept sends meanwhile (magnet KEEP) do not cancel it: the grab fires."""
    sim = parked(firmware_kind=kind)
    settled(sim, 1, MagnetOp.GRAB)
    settled(sim, 2, MagnetOp.RELEASE)
    sim.send(MagnetCommand(3, MagnetOp.GRAB))
    assert any(st.flags & StatusBits.MAGNET_PENDING for _, st in sim.statuses(0.5))
    for seq in range(4, 40):  # 20 Hz goals for 1.8 s, each keeping the magnet as it is
        sim.send(ArmCommand(seq, PARK, (0, 0, 0)))
        sim.run(0.05)
    sim.run(12.0)
    assert sim.last_status().magnet == MagnetReport.ON, "the grab was cancelled by a KEEP"
    assert sim.board.epm.holding and sim.board.epm.ignored_s == 0.0


def test_a_reset_in_the_middle_of_a_change_from_a_known_state_reports_unknown():
    sim = parked()
    settled(sim, 1, MagnetOp.RELEASE)
    assert sim.last_status().magnet == MagnetReport.OFF
    sim.send(MagnetCommand(2, MagnetOp.GRAB))
    sim.run(0.3)
    sim.board.brownout(sim.now)
    after = sim.statuses(0.1)
    assert after and all(st.magnet == MagnetReport.UNKNOWN for _, st in after)


@pytest.mark.parametrize("load", [0.3, -0.3])
def test_a_servo_stopped_short_of_its_goal_has_not_arrived(load):
    """A load beyond the compliance band holds servo 2 off its goal with Moving 0: the magnet
    action tied to the arrival waits, whichever side of the goal the horn stops on."""
    board = BoardModel(start_ticks=PARK, arm=None)
    sim = SimCompanion(board)
    sim.run(0.1)
    servo = board.servos[1]
    servo.table[Addr.CW_COMPLIANCE_SLOPE] = servo.table[Addr.CCW_COMPLIANCE_SLOPE] = 128
    servo.external_load = load
    sim.send(ArmCommand(1, AWAY, (0, 0, 0), MagnetOp.GRAB))
    sim.run(3.0)
    assert servo.get(Addr.MOVING) == 0
    assert abs(servo.position - AWAY[1]) > BAND
    assert sim.last_status().flags & StatusBits.MAGNET_PENDING
    assert sim.board.epm.cycles == 0 and sim.last_status().magnet == MagnetReport.UNKNOWN


# ---------------------------------------------------------------- the transmit path


def test_a_burst_that_overflows_the_transmit_path_is_counted_and_said_in_the_next_status():
    """Each PING is answered by a 32-byte STATUS: 8 times its own bytes. The 128-byte ring and
    the core's 512-byte buffer fill, and frames are dropped, as on the board."""
    sim = parked()
    sim.board.receive(encode(Ping()) * 60, sim.now)
    seen = [st for _, st in sim.statuses(0.5)]
    assert sim.board.firmware.counters.tx_overflow > 0
    flagged = [st for st in seen if st.flags & StatusBits.TX_OVERFLOW]
    assert flagged, "no STATUS said a frame was dropped"
    assert not seen[-1].flags & StatusBits.TX_OVERFLOW  # said once, then clear
    assert isinstance(seen[-1], StatusReport)
