"""The process writes a move's board frame before it answers the command (latency first)."""

from __future__ import annotations

import contextlib
import itertools
import os
import socket
import time
import tty
from pathlib import Path

from mavlink_defs.generated import payload_ctrl as dialect
from mcu_emulator.firmware import FirmwareConfig
from payload_ctrl.app.process import Endpoints, PayloadProcess
from payload_ctrl.app.recording import TO_BOARD, read_board_log, read_tlog
from payload_ctrl.board.protocol import (
    COMMAND_IDS,
    NO_SEQ,
    ArmCommand,
    BacaDecoder,
    MagnetReport,
    ServoReport,
    StatusFlags,
    StatusReport,
    encode,
)
from payload_ctrl.config import load_config
from payload_ctrl.tools.demo import free_udp_port


def test_the_board_frame_goes_out_before_the_in_progress_ack(tmp_path: Path):
    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    port = free_udp_port()
    ticks = itertools.count()
    process = PayloadProcess(
        load_config(None),
        None,
        Endpoints(f"udpin:127.0.0.1:{port}", os.ttyname(slave), tmp_path / "rec"),
        wall=lambda: 1_700_000_000.0 + next(ticks) * 1e-3,  # every record 1 ms after the last
    )
    park = FirmwareConfig.for_arm().park_ticks
    status = encode(
        StatusReport(
            NO_SEQ, 1, StatusFlags.NONE, MagnetReport.OFF, (False,) * 3, 120, 0,
            tuple(ServoReport(t) for t in park),  # type: ignore[arg-type]
        )
    )  # fmt: skip
    mav = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        end = time.monotonic() + 3.0
        while process.core.arm_state.name != "PARKED" and time.monotonic() < end:
            os.write(master, status)
            time.sleep(0.01)
            process.step(time.monotonic())
        assert process.core.arm_state.name == "PARKED"
        move = mav.command_long_encode(1, 50, 47100, 0, 12, 0, 0, 0, 0.05, 0.0, 0.25)
        sock.sendto(move.pack(mav), ("127.0.0.1", port))
        decoder = BacaDecoder(COMMAND_IDS)
        frames: list[object] = []
        end = time.monotonic() + 3.0
        while not any(isinstance(f, ArmCommand) for f in frames) and time.monotonic() < end:
            time.sleep(0.005)
            process.step(time.monotonic())
            with contextlib.suppress(BlockingIOError):
                frames += decoder.feed(os.read(master, 4096))
        assert any(isinstance(f, ArmCommand) for f in frames)
    finally:
        process.close()
        sock.close()
        os.close(master)
        os.close(slave)
    sent = [r.time_us for r in read_board_log(tmp_path / "rec.board") if r.direction == TO_BOARD]
    parse = dialect.MAVLink(None)
    acks = [
        t
        for t, packet in read_tlog(tmp_path / "rec.tlog")
        for m in parse.parse_buffer(packet) or []
        if m.get_type() == "COMMAND_ACK" and m.command == 47100
    ]
    assert len(sent) == 1 and acks
    assert sent[0] < acks[0]
