"""The serial link's own logic: backoff, silence, no re-send of its own, loop:// and a bare pty."""

from __future__ import annotations

import contextlib
import itertools
import os
import time
import tty
from collections.abc import Iterator
from typing import Any

import pytest

from payload_ctrl.board.framing import BacaDecoder, encode
from payload_ctrl.board.link import open_failure_hint
from payload_ctrl.board.protocol import (
    COMMAND_IDS,
    NO_POSITION,
    NO_SERVO_ID,
    ArmCommand,
    InfoRequest,
    MagnetCommand,
    MagnetOp,
    MagnetReport,
    MsgId,
    ParkCommand,
    Ping,
    RefusalReason,
    StatusBits,
)
from payload_ctrl.board.reports import (
    InfoReport,
    RefusalReport,
    ServoInfo,
    ServoReport,
    StatusReport,
)
from payload_ctrl.core.events import NO_SEQ
from payload_ctrl.core.identity import AX12A_MODEL
from payload_ctrl.errors import InvalidInputError
from tests.settings import board_link


def status(seq: int = 1, boot: int = 1) -> bytes:
    return encode(StatusReport(seq, boot, StatusBits.NONE, MagnetReport.OFF, (False,) * 3, 120, 0))


def test_missing_device_is_retried_with_doubling_backoff(tmp_path):
    # binary fractions of a second, so the sums are exact
    link = board_link(str(tmp_path / "nothing"), backoff_s=0.125, backoff_max_s=0.5)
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


def test_commands_while_closed_are_counted_and_never_sent_later():
    # A command that could not go out is dropped: after the port opens, the link sends a PING
    # and nothing else (the core, which knows whether a request still wants it, re-sends).
    link = board_link("loop://")
    sent: list[bytes] = []
    link.on_bytes_out = sent.append
    assert link.send(ArmCommand(3, (512, 600, 300), (0, 0, 0)), 0.0) is False
    assert link.send(ParkCommand(9), 0.0) is False
    assert link.send(MagnetCommand(2, MagnetOp.RELEASE), 0.0) is False
    assert link.counters.not_sent == 3
    assert sent == []
    assert link.open(0.0)
    echo = link._port.read(100)  # loop:// returns what was written
    assert BacaDecoder(COMMAND_IDS).feed(echo) == [Ping()]
    assert b"".join(sent) == echo == encode(Ping())
    assert link.counters.pings_sent == 1


def test_echoed_commands_are_not_taken_as_reports():
    link = board_link("loop://")
    link.open(0.0)
    link.send(ParkCommand(1), 0.0)
    assert link.poll(0.01) == []
    assert link.drops.unknown_id == 2  # the ping sent on open and the park


def test_pty_reports_liveness_silence_reopens_and_resets_are_counted():
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    try:
        link = board_link(path, status_timeout_s=0.2, reopen_after_s=0.5, backoff_s=0.05)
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
        board_link("loop://", status_timeout_s=bad)


def test_a_full_port_keeps_the_rest_and_delivers_everything_in_order():
    master, slave = os.openpty()
    tty.setraw(slave)
    tty.setraw(master)
    try:
        link = board_link(os.ttyname(slave))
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
        link = board_link(os.ttyname(slave))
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


@contextlib.contextmanager
def raw_pty() -> Iterator[tuple[int, str]]:
    """A raw pseudo-terminal: its non-blocking master end and the device path of its slave."""
    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    try:
        yield master, os.ttyname(slave)
    finally:
        os.close(master)
        os.close(slave)


def test_every_byte_the_port_takes_is_reported_as_written_pings_included():
    with raw_pty() as (master, path):
        link = board_link(path)
        written: list[bytes] = []
        link.on_bytes_out = written.append
        assert link.open(0.0)
        commands = [ArmCommand(k, (512, 600 + k, 300), (0, 0, 0)) for k in range(200)]
        for k, command in enumerate(commands):
            link.send(command, 0.001 * k)
        received = bytearray()
        for k in range(2000):  # a full tty buffer leaves bytes for later polls
            link.poll(1.0 + 0.001 * k)
            with contextlib.suppress(BlockingIOError):
                received += os.read(master, 65536)
            if not link.wants_write() and len(received) >= sum(map(len, written)):
                break
        assert bytes(received) == b"".join(written)
        assert BacaDecoder(COMMAND_IDS).feed(bytes(received)) == [Ping(), *commands]
        assert link.counters.bytes_out == len(received)


def test_a_byte_arriving_after_an_empty_read_is_taken_not_a_lost_device(monkeypatch):
    import select as real_select

    import payload_ctrl.board.link as link_module

    with raw_pty() as (master, path):
        link = board_link(path)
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


def test_a_port_whose_other_end_hung_up_is_a_lost_device():
    master, slave = os.openpty()
    tty.setraw(slave)
    link = board_link(os.ttyname(slave))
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


def test_a_port_that_does_not_open_is_said_at_warning_with_what_to_try(tmp_path, caplog):
    link = board_link(str(tmp_path / "ttyNOPE"), backoff_s=0.1, backoff_max_s=0.4)
    with caplog.at_level("DEBUG", logger="payload_ctrl.board.link"):
        for now in (0.0, 1.0, 2.0, 3.0):
            link.poll(now)
    warnings = [r for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1  # once, not at every retry
    text = warnings[0].getMessage()
    assert "cannot open" in text and "ttyNOPE" in text
    assert "/dev/serial/by-id/" in text and "board.url (--board)" in text
    assert link.counters.open_failures == 4
    link.poll(100.0)  # a minute later it is said again
    assert len([r for r in caplog.records if r.levelname == "WARNING"]) == 2


def test_a_port_without_permission_points_at_the_dialout_group():
    assert "dialout" in open_failure_hint(PermissionError(13, "Permission denied"))


def test_after_a_connect_a_ping_then_once_the_board_answers_one_info_request():
    with raw_pty() as (master, path):
        link = board_link(path)
        assert link.open(0.0)
        decoder = BacaDecoder(COMMAND_IDS)
        assert decoder.feed(os.read(master, 100)) == [Ping()]  # the open sends a PING only
        link.poll(0.001)
        os.write(master, status(boot=1) + status(boot=1))
        for k in range(50):
            if link.poll(0.002 + 0.001 * k):
                break
        link.poll(0.1)
        assert decoder.feed(os.read(master, 100)) == [InfoRequest()]  # once, not per STATUS
        assert link.counters.info_requests_sent == 1
        link.close()
        assert link.open(1.0)
        assert decoder.feed(os.read(master, 100)) == [Ping()]  # a new connection asks again


def test_info_is_asked_again_after_a_board_reset_a_servo_back_or_no_answer_once_a_second():
    silent = (ServoReport(512), ServoReport(NO_POSITION), ServoReport(512))

    answering = (ServoReport(512), ServoReport(512), ServoReport(512))

    def report(
        boot: int, servos: tuple[ServoReport, ServoReport, ServoReport] = answering
    ) -> bytes:
        flags, magnet = StatusBits.NONE, MagnetReport.OFF
        return encode(StatusReport(1, boot, flags, magnet, (False,) * 3, 120, 0, servos))

    with raw_pty() as (master, path):
        link = board_link(path)
        decoder = BacaDecoder(COMMAND_IDS)

        def asked(data: bytes, now: float) -> list[Any]:
            os.write(master, data)
            for k in range(50):
                if link.poll(now + 0.001 * k):
                    break
            time.sleep(0.01)
            try:
                return decoder.feed(os.read(master, 100))
            except BlockingIOError:
                return []

        servo = ServoInfo(1, AX12A_MODEL, 24, 1023, 1023)
        info = encode(InfoReport((1, 1, 0), 0, NO_SERVO_ID, (servo, servo, servo)))
        assert link.open(0.0)
        assert decoder.feed(os.read(master, 100)) == [Ping()]
        assert asked(report(1), 0.1) == [InfoRequest()]
        assert asked(report(1), 0.5) == [], "the answer may still come"
        assert asked(report(1), 1.1) == [InfoRequest()], "no INFO answered: asked again"
        assert asked(info + report(1, silent), 2.2) == []
        assert asked(report(1), 2.3) == [InfoRequest()], "a silent servo answers again"
        assert asked(info + report(2), 2.4) == [], "within a second of the last: not yet"
        assert asked(report(2), 3.4) == [InfoRequest()], "the reset's question, once it may"
        assert asked(info + report(2), 4.5) == [], "answered: nothing more to ask"
        refused = RefusalReport(NO_SEQ, RefusalReason.UNKNOWN_ID, MsgId.INFO_REQUEST)
        assert asked(report(3), 6.0) == [InfoRequest()]
        assert asked(encode(refused) + report(3), 7.5) == [InfoRequest()], (
            "a refusal after an INFO on this connection is no older firmware: asked again"
        )
        unread = ServoInfo(2, 0, 0, 0, 0)
        no_model = encode(InfoReport((1, 1, 0), 0, NO_SERVO_ID, (servo, unread, servo)))
        assert asked(no_model + report(3), 9.0) == [InfoRequest()], (
            "no model for a servo that answers: asked again"
        )
        assert asked(info + report(3), 10.5) == []
        assert link.counters.info_requests_sent == 7
        link.close()
        assert link.open(11.0)
        assert decoder.feed(os.read(master, 100)) == [Ping()]
        assert asked(report(3), 11.1) == [InfoRequest()], "a new connection: what is it?"
        assert asked(encode(refused) + report(3), 12.5) == [], "an older firmware: never again"
        assert asked(report(4), 14.0) == []
        assert link.counters.info_requests_sent == 8
