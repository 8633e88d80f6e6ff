"""Board link figures: codec cost per frame against a same-run floor, and link throughput at
115200 baud over a real pty against the wire's own limit (frame bytes x 10 bits / baud).

Run: ``.venv/bin/python bench/bench_board.py``.
"""

from __future__ import annotations

import select
import signal
import statistics
import struct
import subprocess
import sys
import time
import timeit
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, run by path

from payload_ctrl.board.framing import BacaDecoder, Message, encode
from payload_ctrl.board.protocol import (
    COMMAND_IDS,
    REPORT_IDS,
    ArmCommand,
    MagnetOp,
    MagnetReport,
    StatusBits,
)
from payload_ctrl.board.reports import ServoReport, StatusReport
from tests.settings import board_link

BAUD = 115200
STATUS = StatusReport(
    last_seq=0x0010,
    boot_count=3,
    flags=StatusBits.SERVO_ERROR,
    magnet=MagnetReport.ON,
    moving=(True, False, False),
    voltage_dv=120,
    rx_errors=0,
    servos=(
        ServoReport(512, 100, 0, 32),
        ServoReport(853, -50, 0, 33),
        ServoReport(171, 0, 32, 34),
    ),
)
COMMAND = ArmCommand(0x0010, (512, 853, 171), (90, 135, 135), MagnetOp.GRAB)


def per_call_us(fn: Callable[[], object], number: int = 20000, repeat: int = 7) -> float:
    """Median microseconds a call over ``repeat`` runs of ``number`` calls."""
    runs = timeit.repeat(fn, number=number, repeat=repeat)
    return statistics.median(runs) / number * 1e6


def codec_figures(msg: Message) -> tuple[float, float]:
    """(codec encode + decode us, floor us) for one frame of ``msg``."""
    dec = BacaDecoder(COMMAND_IDS | REPORT_IDS)

    def codec() -> object:
        return dec.feed(encode(msg))

    payload = msg.payload()
    fmt = msg.STRUCT
    fields = fmt.unpack(payload)
    head = struct.Struct("<BBB")

    def floor() -> object:
        # the least any codec does: pack the fields, frame and sum them, unpack them again
        body = head.pack(0x62, len(payload) + 1, msg.MSG_ID) + fmt.pack(*fields)
        frame = body + bytes((sum(body) & 0xFF,))
        return fmt.unpack(frame[3:-1]), sum(frame[:-1]) & 0xFF == frame[-1]

    assert dec.feed(encode(msg)) == [msg]
    return per_call_us(codec), per_call_us(floor)


def link_throughput(seconds: float = 3.0) -> tuple[float, float, int]:
    """(statuses a second the link took, the wire's limit, frames dropped) at 115200 on a pty.

    The emulator runs as its own process (``python -m mcu_emulator``), as a board would.
    """
    proc = subprocess.Popen(
        [sys.executable, "-m", "mcu_emulator", "--status-hz", "5000", "--start-parked"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        link = board_link(proc.stdout.readline().strip(), baud=BAUD)
        t_end = time.monotonic() + 0.5  # warm up: connect, first frames
        while time.monotonic() < t_end:
            link.poll(time.monotonic())
            time.sleep(0.001)
        start_count, t0 = link.counters.statuses, time.monotonic()
        while time.monotonic() - t0 < seconds:
            fd = link.fileno()
            if fd is not None:
                select.select([fd], [], [], 0.01)
            link.poll(time.monotonic())
        elapsed = time.monotonic() - t0
        taken = link.counters.statuses - start_count
        dropped = link.drops.dropped
        link.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=5)
    frame_bytes = len(encode(STATUS))
    wire = BAUD / (frame_bytes * 10)
    return taken / elapsed, wire, dropped


def main() -> None:
    print("board codec: encode + decode one frame (median of 7 x 20000)")
    for name, msg in (("STATUS (32 B)", STATUS), ("ARM_COMMAND (19 B)", COMMAND)):
        codec_us, floor_us = codec_figures(msg)
        print(
            f"  {name:20s} codec {codec_us:6.2f} us   floor (struct pack/unpack + frame sum)"
            f" {floor_us:5.2f} us   ratio {codec_us / floor_us:4.2f}x"
        )
    rate, wire, dropped = link_throughput()
    print("board link over a real pty, emulator process at 115200 baud, STATUS frames of 32 B")
    print(
        f"  {rate:6.1f} frames/s taken   wire limit {wire:6.1f} frames/s"
        f"   {100.0 * rate / wire:5.1f} % of the wire (goal >= 95 %)   dropped {dropped}"
    )


if __name__ == "__main__":
    main()
