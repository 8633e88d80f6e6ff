"""ROBOTIS's unmodified dynamixel-sdk (PortHandler, PacketHandler(1.0), GroupSyncWrite) on the
emulated servo bus (``--servo-bus pty``): alone on it (the board held in reset), and while the
board's firmware polls the same bus (two masters: collisions)."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from dynamixel_sdk import (
    COMM_RX_CORRUPT,
    COMM_SUCCESS,
    ERRBIT_OVERLOAD,
    ERRBIT_RANGE,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
    port_handler,
)

from mcu_emulator.ax12 import MODEL_NUMBER, Addr
from mcu_emulator.board import BoardModel
from mcu_emulator.dynamixel import Instruction, encode_packet
from mcu_emulator.firmware import FirmwareConfig
from mcu_emulator.runner import EmulatedBoard

PARK = FirmwareConfig.for_arm().park_ticks
Sdk = tuple[EmulatedBoard, PortHandler, PacketHandler]

pytestmark = pytest.mark.slow


@pytest.fixture
def bus(
    monkeypatch: pytest.MonkeyPatch,
) -> Iterator[tuple[EmulatedBoard, PortHandler, PacketHandler]]:
    """The tool on the servo bus, the board's STM32 held in reset once it has set the servos
    up (two masters talking at once collide: the tool has the bus alone)."""
    board = booted_board(monkeypatch)
    board.hold_in_reset(True)
    yield from tool_on(board)


@pytest.fixture
def shared(
    monkeypatch: pytest.MonkeyPatch,
) -> Iterator[tuple[EmulatedBoard, PortHandler, PacketHandler]]:
    """The tool on the servo bus while the board's firmware polls it."""
    yield from tool_on(booted_board(monkeypatch))


def booted_board(monkeypatch: pytest.MonkeyPatch) -> EmulatedBoard:
    # the sdk's allowance for a USB adapter's latency (16 ms), raised: here the servos are a
    # Python thread on a shared machine, which may not run within 16 ms under load
    monkeypatch.setattr(port_handler, "LATENCY_TIMER", 250)
    board = EmulatedBoard(servo_bus="pty", model=BoardModel(start_ticks=PARK)).start()
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:  # its boot: the servos set up, torque on
        with board.lock:
            if all(s.get(Addr.TORQUE_ENABLE) == 1 for s in board.model.servos):
                return board
        time.sleep(0.01)
    board.stop()
    raise AssertionError("the board never set the servos up")


def tool_on(board: EmulatedBoard) -> Iterator[tuple[EmulatedBoard, PortHandler, PacketHandler]]:
    with board:
        assert board.servo_bus_path is not None
        port = PortHandler(board.servo_bus_path)
        assert port.openPort() and port.setBaudRate(115200)
        try:
            yield board, port, PacketHandler(1.0)
        finally:
            port.closePort()


def test_ping_read_and_a_group_sync_write_move_the_servos(bus):
    _, port, ph = bus
    for ident in (1, 2, 3):
        model, result, error = ph.ping(port, ident)
        assert (model, result, error) == (MODEL_NUMBER, COMM_SUCCESS, 0)
    position, result, _ = ph.read2ByteTxRx(port, 1, Addr.PRESENT_POSITION)
    assert result == COMM_SUCCESS and position == PARK[0]
    sync = GroupSyncWrite(port, ph, Addr.GOAL_POSITION, 2)
    for ident, goal in ((1, 600), (2, 700), (3, 300)):
        assert sync.addParam(ident, [goal & 0xFF, goal >> 8])
    assert sync.txPacket() == COMM_SUCCESS
    goals = []
    for ident in (1, 2, 3):
        goal, result, _ = ph.read2ByteTxRx(port, ident, Addr.GOAL_POSITION)
        assert result == COMM_SUCCESS
        goals.append(goal)
    assert goals == [600, 700, 300]


def test_a_tool_at_another_baud_hears_nothing_and_a_reset_servo_is_found_at_1_mbps(bus):
    _, port, ph = bus
    assert port.setBaudRate(1_000_000)
    _, result, _ = ph.ping(port, 3)
    assert result != COMM_SUCCESS  # the servos talk at their 115200 register
    assert port.setBaudRate(115200)
    result, _ = ph.factoryReset(port, 3)
    assert result == COMM_SUCCESS  # answered under the old id and baud
    _, result, _ = ph.ping(port, 3)
    assert result != COMM_SUCCESS
    assert port.setBaudRate(1_000_000)
    model, result, _ = ph.ping(port, 1)  # factory id 1 at 1 Mbps: not lost
    assert (model, result) == (MODEL_NUMBER, COMM_SUCCESS)


def test_overload_shutdown_lock_and_ranges_as_the_manual_says(bus):
    board, port, ph = bus
    board.set_servo_fault(1, overload=True)
    _, _, error = ph.ping(port, 2)
    assert error & ERRBIT_OVERLOAD
    limit, _, _ = ph.read2ByteTxRx(port, 2, Addr.TORQUE_LIMIT)
    enable, _, _ = ph.read1ByteTxRx(port, 2, Addr.TORQUE_ENABLE)
    assert (limit, enable) == (0, 1)  # Torque Limit -> 0, Torque Enable untouched
    board.set_servo_fault(1, overload=False)
    assert ph.write2ByteTxRx(port, 2, Addr.TORQUE_LIMIT, 1023) == (COMM_SUCCESS, 0)
    limit, _, _ = ph.read2ByteTxRx(port, 2, Addr.TORQUE_LIMIT)
    assert limit == 1023
    assert ph.write2ByteTxRx(port, 3, Addr.PUNCH, 0x400)[1] & ERRBIT_RANGE
    assert ph.write1ByteTxRx(port, 3, Addr.LOCK, 1) == (COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 3, Addr.LOCK, 0)[1] & ERRBIT_RANGE
    assert ph.write1ByteTxRx(port, 3, Addr.RETURN_DELAY_TIME, 10)[1] & ERRBIT_RANGE


@pytest.mark.parametrize("rdt", [0, 250])
def test_an_answer_comes_no_earlier_than_the_wire_allows(bus, rdt):
    """From the last byte the tool wrote: the instruction's own wire time, the Return Delay Time
    (x 2 us) and the answer's wire time, whatever the pty's speed."""
    _, port, ph = bus
    assert ph.write1ByteTxRx(port, 1, Addr.RETURN_DELAY_TIME, rdt)[0] == COMM_SUCCESS
    ping = encode_packet(1, Instruction.PING)
    floor = (len(ping) + 6) * 10 / 115200 + rdt * 2e-6
    elapsed = []
    for _ in range(20):
        port.clearPort()
        written = time.perf_counter()  # before the write (a pty's is instant): after it, the
        port.writePort(list(ping))  # emulator's thread may run first and the clock read late
        got: list[int] = []
        while len(got) < 6 and time.perf_counter() - written < 1.0:
            got += port.readPort(6 - len(got))
        elapsed.append(time.perf_counter() - written)
        assert bytes(got) == encode_packet(1, 0)
    assert min(elapsed) >= floor, (min(elapsed), floor)


def test_a_tool_talking_while_the_board_polls_collides_with_it_now_and_then(shared):
    """Two masters on one half-duplex wire: the board polls about half of the time, so some of
    the tool's PINGs meet its traffic and fail (garbled both ways), and the others succeed."""
    board, port, ph = shared
    results = []
    for _ in range(12):
        try:
            model, result, _ = ph.ping(port, 1)
        except IndexError:
            # the SDK takes any well-formed status from id 1 as its READ's answer: when it is the
            # servo's answer to the board's own command (no parameters), its ping indexes a
            # short read (protocol1_packet_handler.ping, data_read[1]): a collision too
            model, result = 0, COMM_RX_CORRUPT
        results.append(result == COMM_SUCCESS and model == MODEL_NUMBER)
        time.sleep(0.003)
    assert any(results) and not all(results), results
    assert board.model.bus.master_collisions > 0
