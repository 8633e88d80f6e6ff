"""The serial link's own logic: backoff, silence, re-send, loop:// and a bare pty."""

from __future__ import annotations

import itertools
import os
import tty

import pytest

from payload_ctrl.board.link import BoardLink
from payload_ctrl.board.protocol import (
    COMMAND_IDS,
    ArmCommand,
    BacaDecoder,
    MagnetCommand,
    MagnetOp,
    MagnetReport,
    ParkCommand,
    Ping,
    StatusFlags,
    StatusReport,
    encode,
)
from payload_ctrl.errors import InvalidInputError


def status(seq: int = 1, boot: int = 1) -> bytes:
    return encode(StatusReport(seq, boot, StatusFlags.NONE, MagnetReport.OFF, (False,) * 3, 120, 0))


def test_missing_device_is_retried_with_doubling_backoff(tmp_path):
    # binary fractions of a second, so the sums are exact
    link = BoardLink(str(tmp_path / "nothing"), backoff_s=0.125, backoff_max_s=0.5)
    attempts = []
    for k in range(0, 256):
        now = k / 128.0
        before = link.counters.open_failures
        link.poll(now)
        if link.counters.open_failures > before:
            attempts.append(now)
    gaps = [b - a for a, b in itertools.pairwise(attempts)]
    assert gaps[:3] == [0.125, 0.25, 0.5]
    assert set(gaps[3:]) == {0.5}
    assert not link.connected


def test_commands_while_closed_are_counted_and_the_last_is_kept():
    link = BoardLink("loop://")
    cmd = ArmCommand(3, (512, 600, 300), (0, 0, 0))
    assert link.send(cmd, 0.0) is False
    assert link.send(Ping(), 0.0) is False
    assert link.counters.not_sent == 2
    assert link.last_command == cmd  # a ping never replaces it


def test_loop_url_resends_the_last_command_on_open():
    link = BoardLink("loop://")
    link.send(ParkCommand(9), 0.0)
    assert link.open(0.0)
    echo = link._port.read(100)  # loop:// returns what was written
    assert BacaDecoder(COMMAND_IDS).feed(echo) == [ParkCommand(9), Ping()]
    assert link.counters.resent == 1


def test_echoed_commands_are_not_taken_as_reports():
    link = BoardLink("loop://")
    link.open(0.0)
    link.send(ParkCommand(1), 0.0)
    assert link.poll(0.01) == []
    assert link.drops.unknown_id == 2  # the ping sent on open and the park


def test_pty_reports_liveness_silence_reopens_and_resets_are_counted():
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    try:
        link = BoardLink(path, status_timeout_s=0.2, reopen_after_s=0.5)
        assert link.open(0.0) and link.fileno() is not None
        os.write(master, status(boot=1) + b"\x00garbage" + status(boot=2))
        reports = []
        for k in range(50):
            reports += link.poll(0.001 * k)
            if len(reports) == 2:
                break
        assert [r.boot_count for r in reports if isinstance(r, StatusReport)] == [1, 2]
        assert link.counters.board_resets == 1 and link.drops.garbage_bytes == 8
        assert link.alive(0.1)
        link.poll(0.3)
        assert not link.alive(0.3) and link.counters.timeouts == 1
        link.poll(0.7)  # no status for 0.5 s: close and reopen
        assert not link.connected
        link.poll(0.8)
        assert link.connected and link.counters.opens == 2
    finally:
        os.close(master)
        os.close(slave)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_timing_settings_are_refused(bad):
    with pytest.raises(InvalidInputError):
        BoardLink("loop://", status_timeout_s=bad)


def test_a_full_port_keeps_the_rest_and_delivers_everything_in_order():
    master, slave = os.openpty()
    tty.setraw(slave)
    tty.setraw(master)
    try:
        link = BoardLink(os.ttyname(slave))
        assert link.open(0.0)
        sent = [ParkCommand(seq) for seq in range(10000)]  # 60 kB: more than a pty buffers
        for cmd in sent:
            link.send(cmd, 0.0)
        assert link.wants_write()  # the port took part; the rest waits, nothing dropped
        decoder = BacaDecoder(COMMAND_IDS)
        got = []
        for k in range(2000):
            got += decoder.feed(os.read(master, 65536))
            link.poll(0.001 * k)
            if not link.wants_write() and len(got) >= len(sent) + 1:
                break
        assert got == [Ping(), *sent]  # the ping sent on open comes first
    finally:
        os.close(master)
        os.close(slave)


def test_every_byte_read_is_handed_to_on_bytes_in_as_read_garbage_included():
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        link = BoardLink(os.ttyname(slave))
        chunks: list[bytes] = []
        link.on_bytes_in = chunks.append
        assert link.open(0.0)
        wire = status(boot=1) + b"\x00garbage" + status(boot=2)[:-1] + b"\xff"  # bad checksum
        os.write(master, wire)
        for k in range(50):
            link.poll(0.001 * k)
            if sum(map(len, chunks)) >= len(wire):
                break
        assert b"".join(chunks) == wire
        assert link.counters.statuses == 1 and link.drops.bad_checksum == 1
    finally:
        os.close(master)
        os.close(slave)


def test_a_magnet_frame_is_never_kept_for_a_resend():
    # A release that may not have gone out must not fire on its own after a reconnect.
    link = BoardLink("loop://")
    move = ArmCommand(1, (512, 700, 300), (0, 0, 0))
    link.send(move, 0.0)  # port closed: counted, kept for the re-send
    link.send(MagnetCommand(2, MagnetOp.RELEASE), 0.0)
    assert link.last_command == move
    assert link.counters.not_sent == 2


def test_a_byte_arriving_after_an_empty_read_is_taken_not_a_lost_device(monkeypatch):
    import select as real_select

    import payload_ctrl.board.link as link_module

    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    try:
        link = BoardLink(os.ttyname(slave))
        chunks: list[bytes] = []
        link.on_bytes_in = chunks.append
        assert link.open(0.0)
        frame = status()

        class ByteArrivesNow:
            """The board's STATUS lands between the empty read and the readiness check."""

            @staticmethod
            def select(
                r: list[int], w: list[int], x: list[int], timeout: float
            ) -> tuple[list[int], list[int], list[int]]:
                os.write(master, frame)
                return real_select.select(r, w, x, timeout)

        monkeypatch.setattr(link_module, "select", ByteArrivesNow)
        reports = link.read_available(0.01)
        assert link.connected and link.counters.io_errors == 0
        assert b"".join(chunks) == frame and len(reports) == 1
    finally:
        os.close(master)
        os.close(slave)


def test_a_port_whose_other_end_hung_up_is_a_lost_device():
    master, slave = os.openpty()
    tty.setraw(slave)
    link = BoardLink(os.ttyname(slave))
    try:
        assert link.open(0.0)
        os.close(master)  # the other end hangs up: readable, nothing to read
        master = -1
        assert link.read_available(0.01) == []
        assert not link.connected and link.counters.io_errors == 1
    finally:
        if master >= 0:
            os.close(master)
        link.close()
        os.close(slave)
