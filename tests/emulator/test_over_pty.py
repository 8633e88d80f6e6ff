"""The emulated board over a real pseudo-terminal, seen from the controller's serial link."""

from __future__ import annotations

import os
import re
import select
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import serial

from mcu_emulator.ax12 import Addr
from mcu_emulator.board import BoardModel
from mcu_emulator.dynamixel import ErrorBit, Instruction, PacketDecoder, encode_packet
from mcu_emulator.firmware import FirmwareConfig
from mcu_emulator.runner import EmulatedBoard
from payload_ctrl.board.framing import BacaDecoder
from payload_ctrl.board.link import BoardLink
from payload_ctrl.board.protocol import (
    NO_POSITION,
    REPORT_IDS,
    ArmCommand,
    MagnetCommand,
    MagnetOp,
    MagnetReport,
    Ping,
    RefusalReason,
    StatusBits,
)
from payload_ctrl.board.reports import RefusalReport, Report, StatusReport
from tests.settings import board_link

PARK = FirmwareConfig.for_arm().park_ticks


class Driver:
    """The controller's loop: poll the link with the real clock, collect reports."""

    def __init__(self, link: BoardLink) -> None:
        self.link = link
        self.reports: list[tuple[float, Report]] = []

    def run(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self._once()

    def until(self, what: Callable[[StatusReport], bool], timeout: float = 3.0) -> float:
        """Poll until a STATUS satisfies ``what``; returns the time it arrived."""
        end = time.monotonic() + timeout
        seen = len(self.reports)
        while time.monotonic() < end:
            self._once()
            for t, r in self.reports[seen:]:
                if isinstance(r, StatusReport) and what(r):
                    return t
            seen = len(self.reports)
        raise AssertionError(f"no such status within {timeout} s; last {self.link.last_status}")

    def _once(self) -> None:
        now = time.monotonic()
        for r in self.link.poll(now):
            self.reports.append((now, r))
        time.sleep(0.002)

    def send(self, command: ArmCommand | MagnetCommand | Ping) -> float:
        now = time.monotonic()
        self.link.send(command, now)
        return now

    def refusals(self) -> list[RefusalReport]:
        return [r for _, r in self.reports if isinstance(r, RefusalReport)]


@pytest.fixture
def board(tmp_path: Path) -> Iterator[EmulatedBoard]:
    b = EmulatedBoard(link=str(tmp_path / "board"), model=BoardModel(start_ticks=PARK))
    with b:
        yield b
    assert b.error is None


@pytest.fixture
def driver(board: EmulatedBoard) -> Iterator[Driver]:
    link = board_link(board.path, status_timeout_s=0.2, backoff_s=0.02, backoff_max_s=0.1)
    d = Driver(link)
    d.until(lambda s: not s.flags & StatusBits.PARKING)
    yield d
    link.close()


def test_boot_parks_from_power_on_over_the_pty(tmp_path: Path):
    with EmulatedBoard(link=str(tmp_path / "b")) as b:  # horns at the centre, not parked
        d = Driver(board_link(b.path))
        d.until(lambda s: bool(s.flags & StatusBits.PARKING))
        t = d.until(lambda s: not s.flags & StatusBits.PARKING, timeout=3.0)
        last = d.link.last_status
        assert last is not None  # settled within the compliance band of the arm's weight
        assert all(abs(s.position_ticks - g) <= 8 for s, g in zip(last.servos, PARK, strict=True))
        assert last.boot_count == 1 and t > 0
        d.link.close()


def test_j1_at_10_rpm_takes_about_1_5_s_for_90_degrees(driver: Driver):
    goal = (PARK[0] + 307, PARK[1], PARK[2])
    sent = driver.send(ArmCommand(1, goal, (0, 0, 0)))
    started = driver.until(lambda s: s.last_seq == 1 and s.moving[0])
    arrived = driver.until(lambda s: s.last_seq == 1 and not s.moving[0], timeout=3.0)
    assert started - sent < 0.1
    assert 1.45 <= arrived - sent <= 2.5
    last = driver.link.last_status
    assert last is not None and last.servos[0].position_ticks == goal[0]


def test_out_of_limit_command_is_refused_and_nothing_moves(driver: Driver, board: EmulatedBoard):
    before = board.servo_ticks()
    driver.send(ArmCommand(2, (PARK[0], PARK[1], 100), (0, 0, 0), MagnetOp.GRAB))
    driver.until(lambda s: bool(s.flags & StatusBits.LIMIT_REFUSED))
    driver.run(0.3)
    assert RefusalReport(2, RefusalReason.OUTSIDE_LIMITS, 3) in driver.refusals()
    assert board.servo_ticks() == before
    assert not board.magnet_holding()
    assert driver.link.counters.refusals == 1


def test_magnet_takes_about_a_second_and_survives_a_brownout(driver: Driver, board: EmulatedBoard):
    sent = driver.send(MagnetCommand(3, MagnetOp.GRAB))
    driver.until(lambda s: s.magnet == MagnetReport.MAGNETISING)
    on = driver.until(lambda s: s.magnet == MagnetReport.ON)
    assert 0.95 <= on - sent <= 2.0
    board.brownout()
    after = driver.until(lambda s: s.boot_count == 2)
    assert driver.link.last_status is not None
    assert driver.link.last_status.magnet == MagnetReport.ON
    assert driver.link.last_status.flags & StatusBits.BROWNOUT_RESET
    assert board.magnet_holding()
    assert driver.link.counters.board_resets == 1
    assert driver.link.alive(after)


def test_dropped_and_corrupted_bytes_are_counted_and_survived(driver: Driver, board: EmulatedBoard):
    board.set_line_faults(drop_rate=0.005, corrupt_rate=0.005, seed=1)
    statuses_before = driver.link.counters.statuses
    driver.run(1.0)
    drops = driver.link.drops
    assert drops.dropped + drops.garbage_bytes > 0
    assert driver.link.counters.statuses - statuses_before >= 10
    board.set_line_faults()
    board.set_line_faults(corrupt_rate=0.05, seed=2, rx=True)  # commands get damaged too
    for seq in range(10, 20):
        driver.send(ArmCommand(seq, PARK, (0, 0, 0)))
    driver.run(0.3)
    assert driver.link.last_status is not None and driver.link.last_status.rx_errors > 0
    # alive as of the next status (a loaded machine may delay this test's own polling)
    assert driver.link.alive(driver.until(lambda s: True))


def test_delay_is_seen_as_latency_and_a_long_one_as_a_timeout(driver: Driver, board: EmulatedBoard):
    board.set_latency(0.1)
    driver.run(0.3)
    sent = driver.send(ArmCommand(77, PARK, (0, 0, 0)))
    got = driver.until(lambda s: s.last_seq == 77)
    assert got - sent >= 0.1
    board.set_latency(0.5)
    driver.run(0.4)
    assert driver.link.counters.timeouts >= 1
    board.set_latency(0.0)
    assert driver.link.alive(driver.until(lambda s: True))


def test_servo_that_stops_answering_is_reported(driver: Driver, board: EmulatedBoard):
    board.set_servo_fault(2, silent=True)
    driver.until(lambda s: s.servos[2].position_ticks == NO_POSITION)
    assert driver.link.last_status is not None
    assert driver.link.last_status.flags & StatusBits.SERVO_TIMEOUT
    board.set_servo_fault(2, silent=False)
    driver.until(lambda s: abs(s.servos[2].position_ticks - PARK[2]) <= 8)


def test_stalled_and_overloaded_servos_are_reported(driver: Driver, board: EmulatedBoard):
    held = board.servo_ticks()[1]
    board.set_servo_fault(0, stalled=True)
    board.set_servo_fault(1, overload=True)
    driver.send(ArmCommand(4, (PARK[0] + 50, PARK[1] - 30, PARK[2]), (0, 0, 0)))
    driver.until(lambda s: s.last_seq == 4 and s.servos[0].load == 1023 and s.moving[0])
    last = driver.until(lambda s: bool(s.servos[1].error & ErrorBit.OVERLOAD))
    assert driver.link.last_status is not None
    assert driver.link.last_status.flags & StatusBits.SERVO_ERROR
    assert board.servo_ticks()[:2] == (PARK[0], held)  # blocked; shut down (Torque Limit 0)
    assert driver.link.alive(last)


def test_device_vanishing_is_survived_with_a_reconnect_that_sends_nothing_old(
    driver: Driver, board: EmulatedBoard
):
    link = driver.link
    board.vanish()
    driver.run(0.3)
    assert not link.connected and link.counters.io_errors >= 1
    assert link.counters.open_failures >= 1
    assert not link.alive(time.monotonic())
    driver.send(ArmCommand(42, (PARK[0] + 10, PARK[1], PARK[2]), (0, 0, 0)))
    assert link.counters.not_sent == 1
    board.reappear()
    back = driver.until(lambda s: s.last_seq != 42, timeout=2.0)  # the PING's answer
    assert link.counters.opens == 2 and link.counters.pings_sent == 2
    driver.run(0.3)
    assert link.last_status is not None and link.last_status.last_seq != 42  # never sent
    with board.lock:  # no goal but the park's was ever written
        assert tuple(s.get(Addr.GOAL_POSITION, 2) for s in board.model.servos) == PARK
    assert link.alive(back)


def test_the_servo_bus_pty_speaks_protocol_1(tmp_path: Path):
    with EmulatedBoard(link=str(tmp_path / "b"), servo_bus="pty") as b:
        assert b.servo_bus_path and os.path.exists(b.servo_bus_path)
        b.hold_in_reset(True)  # the tool alone on the bus: two masters at once collide
        with serial.serial_for_url(b.servo_bus_path, baudrate=115200, timeout=0.5) as bus:
            bus.write(encode_packet(2, Instruction.PING))
            answer = bus.read(6)
            bus.write(encode_packet(3, Instruction.READ, b"\x03\x01"))  # its id
            answer2 = bus.read(7)
        assert PacketDecoder().feed(answer)[0].ident == 2
        (p,) = PacketDecoder().feed(answer2)
        assert (p.ident, p.code, p.params) == (3, 0, b"\x03")


def test_threaded_link_delivers_reports_and_sends(board: EmulatedBoard):
    from payload_ctrl.board.link import BoardLinkThread

    threaded = BoardLinkThread(board_link(board.path)).start()
    try:
        _, first = threaded.reports.get(timeout=2.0)
        assert isinstance(first, StatusReport)
        assert threaded.send(ArmCommand(11, PARK, (0, 0, 0)))
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            _, r = threaded.reports.get(timeout=1.0)
            if isinstance(r, StatusReport) and r.last_seq == 11:
                break
        else:
            raise AssertionError("the command was not taken")
        assert threaded.alive()
    finally:
        threaded.stop()
    assert not threaded.link.connected


def test_attached_to_a_given_device(tmp_path: Path):
    master, slave = os.openpty()
    try:
        with EmulatedBoard(device=os.ttyname(slave), model=BoardModel(start_ticks=PARK)) as b:
            assert b.path == os.ttyname(slave)
            decoder = BacaDecoder(REPORT_IDS)
            got: list[object] = []
            end = time.monotonic() + 2.0
            while len(got) < 3 and time.monotonic() < end:
                ready, _, _ = select.select([master], [], [], 0.1)
                if ready:
                    got += decoder.feed(os.read(master, 1024))
            assert len(got) >= 3 and all(isinstance(r, StatusReport) for r in got)
    finally:
        os.close(master)
        os.close(slave)


def test_spy_url_dumps_the_traffic(board: EmulatedBoard, tmp_path: Path):
    dump = tmp_path / "spy.txt"
    link = board_link(f"spy://{board.path}?file={dump}")
    d = Driver(link)
    d.until(lambda s: True)
    link.close()
    # pyserial's hex dump: "time RX   offset  hex bytes  ascii"; decode what it saw arrive
    received = bytearray()
    for line in dump.read_text().splitlines():
        m = re.match(r"\S+ RX\s+[0-9A-F]{4}\s+((?:[0-9A-F]{2} {1,2})+)", line)
        if m:
            received += bytes.fromhex(m.group(1))
    reports = BacaDecoder(REPORT_IDS).feed(bytes(received))
    assert any(isinstance(r, StatusReport) for r in reports)
