"""The AX-12A models on the half-duplex bus, through real Dynamixel Protocol 1.0 bytes."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mcu_emulator.ax12 import Addr, Ax12, baud_of, baud_register
from mcu_emulator.bus import ServoBus
from mcu_emulator.dynamixel import (
    BROADCAST_ID,
    ErrorBit,
    Instruction,
    Packet,
    PacketDecoder,
    encode_packet,
    encode_sync_write,
)

BAUD = 115200.0


def bus_of(*ids: int) -> ServoBus:
    return ServoBus([Ax12.installed(i, BAUD) for i in ids], BAUD)


def status(answer: bytes) -> list[Packet]:
    return PacketDecoder().feed(answer)


# vectors of docs/board-protocol.md, "Servo side"
def test_ping_vector():
    port = bus_of(1).port()
    assert encode_packet(1, Instruction.PING) == bytes.fromhex("ff ff 01 02 01 fb")
    assert port.transfer(bytes.fromhex("ff ff 01 02 01 fb"), 0.0) == bytes.fromhex(
        "ff ff 01 02 00 fc"
    )


def test_read_present_position_vector():
    port = bus_of(1).port()
    assert port.transfer(bytes.fromhex("ff ff 01 04 02 24 02 d2"), 0.0) == bytes.fromhex(
        "ff ff 01 04 00 00 02 f8"
    )


def test_write_goal_vector_sets_the_goal():
    bus = bus_of(1)
    answer = bus.port().transfer(bytes.fromhex("ff ff 01 05 03 1e ff 03 d6"), 0.0)
    assert status(answer) == [Packet(1, 0, b"")]
    assert bus.servos[0].get(Addr.GOAL_POSITION, 2) == 1023


def test_bad_checksum_is_answered_with_the_checksum_bit_and_changes_nothing():
    bus = bus_of(1)
    answer = bus.port().transfer(bytes.fromhex("ff ff 01 05 03 1e ff 03 d7"), 0.0)
    (p,) = status(answer)
    assert p.code & ErrorBit.CHECKSUM
    assert bus.servos[0].get(Addr.GOAL_POSITION, 2) == 512


@pytest.mark.parametrize("code", [0x00, 0x07, 0x55, 0x82])
def test_unknown_instruction_sets_the_instruction_bit(code):
    (p,) = status(bus_of(1).port().transfer(encode_packet(1, code, b"\x01"), 0.0))
    assert p.code & ErrorBit.INSTRUCTION


def test_action_without_reg_write_is_an_instruction_error():
    (p,) = status(bus_of(1).port().transfer(encode_packet(1, Instruction.ACTION), 0.0))
    assert p.code & ErrorBit.INSTRUCTION


def test_goal_outside_the_angle_limits_sets_the_angle_limit_bit_and_is_not_taken():
    bus = bus_of(1)
    port = bus.port()
    limits = (
        bytes((Addr.CW_ANGLE_LIMIT,)) + (200).to_bytes(2, "little") + (800).to_bytes(2, "little")
    )
    assert status(port.transfer(encode_packet(1, Instruction.WRITE, limits), 0.0))[0].code == 0
    goal = bytes((Addr.GOAL_POSITION,)) + (900).to_bytes(2, "little")
    (p,) = status(port.transfer(encode_packet(1, Instruction.WRITE, goal), 0.0))
    assert p.code & ErrorBit.ANGLE_LIMIT
    assert bus.servos[0].get(Addr.GOAL_POSITION, 2) == 512


def test_write_to_a_read_only_address_or_out_of_range_is_a_range_error():
    bus = bus_of(1)
    port = bus.port()
    for params in (b"\x24\x00\x01", b"\x1e\x00\x04", b"\x03\xff"):
        (p,) = status(port.transfer(encode_packet(1, Instruction.WRITE, params), 0.0))
        assert p.code & ErrorBit.RANGE, params.hex()
    assert bus.servos[0].get(Addr.PRESENT_POSITION, 2) == 512
    assert bus.servos[0].ident == 1


def test_broadcast_gets_no_status_packet_but_is_obeyed():
    bus = bus_of(1, 2, 3)
    port = bus.port()
    assert port.transfer(encode_packet(BROADCAST_ID, Instruction.PING), 0.0) == b""
    torque = bytes((Addr.TORQUE_ENABLE, 1))
    assert port.transfer(encode_packet(BROADCAST_ID, Instruction.WRITE, torque), 0.0) == b""
    assert all(s.get(Addr.TORQUE_ENABLE) == 1 for s in bus.servos)


def test_sync_write_reaches_each_servo_and_answers_nothing():
    bus = bus_of(1, 2, 3)
    rows = [(i, (100 * i).to_bytes(2, "little") + (50).to_bytes(2, "little")) for i in (1, 2, 3)]
    assert bus.port().transfer(encode_sync_write(Addr.GOAL_POSITION, rows), 0.0) == b""
    assert [s.get(Addr.GOAL_POSITION, 2) for s in bus.servos] == [100, 200, 300]
    assert [s.get(Addr.MOVING_SPEED, 2) for s in bus.servos] == [50, 50, 50]


def test_reg_write_waits_for_action():
    bus = bus_of(1)
    port = bus.port()
    goal = bytes((Addr.GOAL_POSITION,)) + (700).to_bytes(2, "little")
    port.transfer(encode_packet(1, Instruction.REG_WRITE, goal), 0.0)
    assert bus.servos[0].get(Addr.GOAL_POSITION, 2) == 512
    assert bus.servos[0].get(Addr.REGISTERED) == 1
    assert port.transfer(encode_packet(BROADCAST_ID, Instruction.ACTION), 0.0) == b""
    assert bus.servos[0].get(Addr.GOAL_POSITION, 2) == 700
    assert bus.servos[0].get(Addr.REGISTERED) == 0


def test_reset_restores_the_factory_id_and_baud_so_the_servo_goes_deaf_at_115200():
    bus = bus_of(3)
    port = bus.port()
    assert status(port.transfer(encode_packet(3, Instruction.RESET), 0.0)) == [Packet(3, 0, b"")]
    assert bus.servos[0].ident == 1
    assert baud_of(bus.servos[0].get(Addr.BAUD_RATE)) == 1_000_000
    assert port.transfer(encode_packet(1, Instruction.PING), 0.0) == b""
    assert port.transfer(encode_packet(3, Instruction.PING), 0.0) == b""


def test_status_return_level_zero_answers_only_ping():
    bus = bus_of(1)
    port = bus.port()
    port.transfer(encode_packet(1, Instruction.WRITE, bytes((Addr.STATUS_RETURN_LEVEL, 0))), 0.0)
    assert port.transfer(encode_packet(1, Instruction.READ, b"\x24\x02"), 0.0) == b""
    assert status(port.transfer(encode_packet(1, Instruction.PING), 0.0)) == [Packet(1, 0, b"")]


def test_two_servos_with_one_id_collide_on_the_wire():
    bus = bus_of(1, 1)
    answer = bus.port().transfer(encode_packet(1, Instruction.READ, b"\x03\x01"), 0.0)
    assert bus.collisions == 1
    assert len(answer) == 7


def test_silent_servo_answers_nothing():
    bus = bus_of(1)
    bus.servos[0].silent = True
    assert bus.port().transfer(encode_packet(1, Instruction.PING), 0.0) == b""


def test_baud_register_for_the_thesis_bus():
    assert baud_register(115200) == 16
    assert abs(baud_of(16) - 115200) / 115200 < 0.03


# ---------------------------------------------------------------- motion, simulated time


def _move(servo: Ax12, goal: int, speed: int) -> None:
    servo.table[Addr.TORQUE_ENABLE] = 1
    servo.table[Addr.MOVING_SPEED : Addr.MOVING_SPEED + 2] = speed.to_bytes(2, "little")
    servo.table[Addr.GOAL_POSITION : Addr.GOAL_POSITION + 2] = goal.to_bytes(2, "little")


@pytest.mark.parametrize(("units", "rpm"), [(90, 9.99), (135, 14.985), (0, 59.0), (1023, 59.0)])
def test_moving_speed_sets_the_joint_speed(units, rpm):
    servo = Ax12.installed(1, BAUD, 200.0)
    servo.step(0.0)
    _move(servo, 900, units)
    dt = 0.01
    t = 0.0
    servo.step(t)
    while servo.get(Addr.MOVING):
        t += dt
        servo.step(t)
    expected_s = 700 * 300 / 1023 / (rpm * 6.0)
    assert t == pytest.approx(expected_s, abs=dt * 1.01)
    assert servo.get(Addr.PRESENT_POSITION, 2) == 900


def test_j1_at_10_rpm_takes_about_1_5_s_for_90_degrees():
    servo = Ax12.installed(1, BAUD, 512.0)
    servo.step(0.0)
    _move(servo, 512 + 307, 90)  # 90 degrees = 306.9 ticks
    servo.step(1.45)
    assert servo.get(Addr.MOVING) == 1
    servo.step(1.55)
    assert servo.get(Addr.MOVING) == 0


@given(st.lists(st.floats(0.0005, 0.05), min_size=1, max_size=60))
def test_present_position_is_whole_ticks_and_never_overshoots(steps):
    servo = Ax12.installed(1, BAUD, 300.0)
    servo.step(0.0)
    _move(servo, 700, 300)
    t, last = 0.0, 300
    for dt in steps:
        t += dt
        servo.step(t)
        pos = servo.get(Addr.PRESENT_POSITION, 2)
        assert last <= pos <= 700
        last = pos


def test_stalled_servo_holds_and_reports_full_load():
    servo = Ax12.installed(1, BAUD, 512.0)
    servo.stalled = True
    servo.step(0.0)
    _move(servo, 800, 100)
    servo.step(1.0)
    assert servo.get(Addr.PRESENT_POSITION, 2) == 512
    assert servo.get(Addr.PRESENT_LOAD, 2) & 0x3FF == 1023
    assert servo.get(Addr.MOVING) == 1


def test_overloaded_servo_reports_overload():
    bus = bus_of(1)
    servo = bus.servos[0]
    servo.overload = True
    (p,) = status(bus.port().transfer(encode_packet(1, Instruction.PING), 0.0))
    assert p.code & ErrorBit.OVERLOAD


# ---------------------------------------------------------------- packet codec properties

packets = st.builds(
    Packet,
    st.integers(0, BROADCAST_ID),
    st.integers(0, 255),
    st.binary(max_size=40),
)


@given(st.lists(packets, max_size=6), st.lists(st.integers(1, 17), min_size=1, max_size=9))
def test_packets_round_trip_through_any_split(pkts, cuts):
    stream = b"".join(encode_packet(p.ident, p.code, p.params) for p in pkts)
    dec = PacketDecoder()
    got: list[Packet] = []
    i = k = 0
    while i < len(stream):
        got += dec.feed(stream[i : i + cuts[k % len(cuts)]])
        i += cuts[k % len(cuts)]
        k += 1
    assert got == pkts
    assert dec.garbage_bytes == 0


@given(st.binary(max_size=400))
def test_packet_decoder_never_raises_and_counts_what_it_flags(data):
    dec = PacketDecoder()
    out = dec.feed(data)
    assert dec.bad_checksum == sum(not p.checksum_ok for p in out)


@given(st.binary(max_size=60).filter(lambda b: b"\xff" not in b), packets)
def test_garbage_before_a_packet_is_skipped_and_counted(garbage, pkt):
    dec = PacketDecoder()
    assert dec.feed(garbage + encode_packet(pkt.ident, pkt.code, pkt.params)) == [pkt]
    assert dec.garbage_bytes == len(garbage)


@given(packets, st.integers(0, 200), st.integers(1, 255))
def test_one_corrupted_byte_after_the_length_is_always_caught(pkt, pos, flip):
    frame = bytearray(encode_packet(pkt.ident, pkt.code, pkt.params))
    k = 4 + pos % (len(frame) - 4)  # the instruction, a parameter or the checksum
    frame[k] ^= flip
    (got,) = PacketDecoder().feed(bytes(frame))
    assert not got.checksum_ok


# ---------------------------------------------------------------- two masters on one wire


def test_two_masters_talking_at_once_garble_each_other_one_after_the_other_do_not():
    """Neither master listens before it talks: the one that starts while the other's READ is
    answered is garbled (nothing answers it), and so is what of that answer was still on the
    wire (the AND of the two, the line idle-high)."""
    bus = bus_of(1, 2)
    first, second = bus.port(), bus.port()  # the board and a tool
    read = encode_packet(1, Instruction.READ, bytes((Addr.PRESENT_POSITION, 2)))
    ping = encode_packet(2, Instruction.PING)
    answer = first.exchange(read, 0.0, expect=8, timeout_s=3e-3)
    assert [p.ident for p in status(answer.data)] == [1]
    byte_s = 10 / BAUD
    into = second.exchange(ping, answer.start + 2 * byte_s, expect=6, timeout_s=3e-3)
    assert into.data == b""  # its PING never reached servo 2 whole
    assert bytes(answer.live) != answer.data and answer.live[:2] == answer.data[:2]
    assert bus.master_collisions == 1
    later = second.exchange(ping, answer.end + 1e-3, expect=6, timeout_s=3e-3)
    assert later.data == encode_packet(2, 0) and bytes(later.live) == later.data
    assert bus.master_collisions == 1
