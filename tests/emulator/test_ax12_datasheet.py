"""The AX-12A model against the ROBOTIS e-Manual (AX-12A control table; Protocol 1.0): timing
on the wire, Return Delay Time, baud, Shutdown / Alarm LED, Lock, value ranges, compliance."""

from __future__ import annotations

import pytest

from mcu_emulator.ax12 import Addr, Ax12
from mcu_emulator.board import BoardModel
from mcu_emulator.bus import BusPort, ServoBus, wire_time_s
from mcu_emulator.dynamixel import ErrorBit, Instruction, PacketDecoder, encode_packet
from mcu_emulator.firmware import FirmwareConfig
from payload_ctrl.board.protocol import ArmCommand, MagnetOp, MagnetReport
from tests.emulator.sim import SimCompanion

BAUD = 115200.0
PARK = FirmwareConfig.for_arm().park_ticks


def write(port: BusPort, ident: int, addr: int, *data: int) -> int:
    """WRITE; the status packet's RANGE bit (the standing voltage and temperature bits aside)."""
    answer = port.transfer(encode_packet(ident, Instruction.WRITE, bytes((addr, *data))), 0.0)
    (p,) = PacketDecoder().feed(answer)
    return p.code & ErrorBit.RANGE


def powered(ident: int = 1) -> Ax12:
    servo = Ax12.installed(ident, BAUD)
    servo.table[Addr.TORQUE_ENABLE] = 1
    return servo


# ---------------------------------------------------------------- the wire


@pytest.mark.parametrize("delay_register", [0, 10, 250])
def test_the_answer_waits_the_return_delay_time_after_the_instruction_s_wire_time(delay_register):
    # e-Manual, Return Delay Time (address 5): the delay before the status packet, value x 2 us
    bus = ServoBus([Ax12.installed(1, BAUD)], BAUD)
    bus.servos[0].table[Addr.RETURN_DELAY_TIME] = delay_register
    packet = encode_packet(1, Instruction.READ, bytes((Addr.PRESENT_POSITION, 2)))
    answer = bus.port().exchange(packet, 1.0, expect=8)
    arrived = 1.0 + wire_time_s(len(packet), BAUD)
    assert answer.start == pytest.approx(arrived + delay_register * 2e-6)
    assert answer.end == pytest.approx(answer.start + wire_time_s(8, BAUD))


def test_a_servo_talks_at_its_baud_register_and_a_master_at_another_hears_nothing():
    # e-Manual, Baud Rate (address 4): bps = 2,000,000 / (value + 1); 1 = 1 Mbps
    servo = Ax12.installed(1, 1_000_000.0)
    bus = ServoBus([servo], BAUD)
    ping = encode_packet(1, Instruction.PING)
    assert bus.port(BAUD).transfer(ping, 0.0) == b""
    assert bus.port(1_000_000.0).transfer(ping, 0.1) == encode_packet(1, 0)  # another tool


def test_a_reset_servo_is_found_again_at_one_megabit():
    bus = ServoBus([Ax12.installed(3, BAUD)], BAUD)
    slow, fast = bus.port(), bus.port(1_000_000.0)  # two tools, one after the other
    slow.transfer(encode_packet(3, Instruction.RESET), 0.0)  # factory: id 1, 1 Mbps
    assert fast.transfer(encode_packet(1, Instruction.PING), 0.1) == encode_packet(1, 0)
    fast.transfer(encode_packet(1, Instruction.WRITE, bytes((Addr.BAUD_RATE, 16))), 0.1)
    assert slow.transfer(encode_packet(1, Instruction.PING), 0.2) == encode_packet(1, 0)


def test_the_boards_50_hz_poll_of_three_servos_takes_about_9_ms_of_bus():
    board = BoardModel(start_ticks=PARK)
    board.advance(0.5)
    polls: list[float] = []  # one servo read a main-loop pass, back to back: a poll
    while len(polls) < 22:
        now, bus = board.next_deadline(), board.firmware_bus
        before, free_at = bus.busy_s, bus.free_at
        board.step(now)
        if bus.busy_s > before:
            if polls and now <= free_at:
                polls[-1] += bus.busy_s - before
            else:
                polls.append(bus.busy_s - before)
    polls = polls[1:-1]  # whole ones
    # 3 x (READ 8 bytes + 0.5 ms return delay + a 19-byte answer: Torque Limit .. Moving), one
    # of them read from Torque Enable on (a 29-byte answer) in turn, at 115200: 9.4 ms
    poll = wire_time_s(2 * 27 + 37, BAUD) + 3 * 500e-6
    assert polls == pytest.approx([poll] * len(polls))


# ---------------------------------------------------------------- errors, shutdown, lock


def test_overload_shutdown_sets_torque_limit_to_zero_and_rewriting_it_recovers():
    # e-Manual, Shutdown (address 18): with an error whose bit is set there, Torque Limit -> 0;
    # writing Torque Limit again gives the torque back. Torque Enable is left as it is.
    servo = powered()
    bus = ServoBus([servo], BAUD)
    servo.overload = True
    servo.step(0.0)
    assert servo.get(Addr.TORQUE_LIMIT, 2) == 0 and servo.get(Addr.TORQUE_ENABLE) == 1
    assert servo.led_lit  # Alarm LED's default 36 has the overload bit
    servo.overload = False
    assert write(bus.port(), 1, Addr.TORQUE_LIMIT, 0xFF, 0x03) == 0
    servo.step(0.1)
    assert servo.get(Addr.TORQUE_LIMIT, 2) == 1023 and not servo.led_lit


def test_without_the_shutdown_bit_an_overload_keeps_the_torque():
    servo = powered()
    servo.table[Addr.SHUTDOWN] = 0
    servo.table[Addr.ALARM_LED] = 0
    servo.overload = True
    servo.step(0.0)
    assert servo.error_bits() & ErrorBit.OVERLOAD
    assert servo.get(Addr.TORQUE_LIMIT, 2) == 1023 and not servo.led_lit


def test_lock_stays_set_until_a_power_cycle():
    # e-Manual, Lock (address 47): once 1, EEPROM cannot be written and only a power-off clears it
    bus = ServoBus([powered()], BAUD)
    port = bus.port()
    assert write(port, 1, Addr.LOCK, 1) == 0
    assert write(port, 1, Addr.LOCK, 0) == ErrorBit.RANGE
    assert write(port, 1, Addr.RETURN_DELAY_TIME, 0) == ErrorBit.RANGE
    port.transfer(encode_packet(1, Instruction.RESET), 0.0)
    assert bus.servos[0].get(Addr.LOCK) == 1
    bus.servos[0].power_cycle()
    assert bus.servos[0].get(Addr.LOCK) == 0


@pytest.mark.parametrize(
    ("addr", "ok", "bad"),
    [
        (Addr.TEMPERATURE_LIMIT, (0, 100), (101,)),
        (Addr.MIN_VOLTAGE_LIMIT, (50, 250), (49, 251)),
        (Addr.MAX_VOLTAGE_LIMIT, (50, 250), (49, 251)),
        (Addr.PUNCH, (0x20, 0x3FF), (0x1F, 0x400)),
    ],
)
def test_value_ranges_of_the_control_table(addr, ok, bad):
    # e-Manual control table: Temperature Limit 0-100, Voltage Limits 50-250, Punch 0x20-0x3FF
    port = ServoBus([powered()], BAUD).port()
    size = 2 if addr == Addr.PUNCH else 1
    for value in ok:
        assert write(port, 1, addr, *value.to_bytes(size, "little")) == 0
    for value in bad:
        assert write(port, 1, addr, *value.to_bytes(size, "little")) == ErrorBit.RANGE


# ---------------------------------------------------------------- compliance under load


def test_a_loaded_servo_settles_inside_its_compliance_band_and_reports_the_load():
    # e-Manual, Compliance Margin / Slope: no torque within the margin, then rising along the slope
    servo = powered()
    servo.external_load = -0.15  # pulled towards lower ticks
    servo.step(0.0)
    servo.table[Addr.GOAL_POSITION : Addr.GOAL_POSITION + 2] = (600).to_bytes(2, "little")
    servo.step(5.0)
    position = servo.get(Addr.PRESENT_POSITION, 2)
    assert 600 - 8 <= position < 600 - 1
    assert servo.get(Addr.MOVING) == 0
    load = servo.get(Addr.PRESENT_LOAD, 2)
    assert not load & 0x400 and load == round(0.15 * 1023)  # it pushes CCW against the load
    servo.table[Addr.CW_COMPLIANCE_SLOPE] = 8  # a stiffer slope: closer to the goal
    servo.step(5.1)
    assert position < servo.get(Addr.PRESENT_POSITION, 2) < 600


def test_gravity_loads_joints_2_and_3_and_every_move_and_magnet_action_still_finishes():
    sim = SimCompanion(BoardModel(start_ticks=PARK))
    sim.run(0.1)
    loads = set()
    for seq, (goal, op) in enumerate(
        [
            ((600, 600, 400), MagnetOp.GRAB),
            ((450, 700, 300), MagnetOp.RELEASE),
            (PARK, MagnetOp.GRAB),
        ],
        start=1,
    ):
        sim.send(ArmCommand(seq, goal, (0, 0, 0), op))
        sim.run(4.0)
        last = sim.last_status()
        assert last.last_seq == seq and not any(last.moving)
        assert last.magnet == (MagnetReport.ON if op == MagnetOp.GRAB else MagnetReport.OFF)
        assert last.servos[1].position_ticks != goal[1]  # near, not on: the arm's weight
        loads.add(last.servos[1].load)
    assert len(loads) == 3  # the load follows the pose
