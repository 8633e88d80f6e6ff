"""``python -m mcu_emulator``: run an emulated board on a pty (path printed first) or a device."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from mcu_emulator import state_file
from mcu_emulator.ax12 import Addr
from mcu_emulator.board import BoardModel
from mcu_emulator.faults import LineFaults
from mcu_emulator.firmware import FirmwareConfig
from mcu_emulator.runner import EmulatedBoard


def _rate(text: str) -> float:
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{text}: need a rate in 0..1")
    return value


def _servo(text: str) -> int:
    value = int(text)
    if not 1 <= value <= 3:
        raise argparse.ArgumentTypeError(f"{text}: servos are 1..3")
    return value - 1


def _assignment(what: str, hi: int) -> Callable[[str], tuple[int, int]]:
    """A parser of ``N=VALUE``: servo N 1..3 (as its index 0..2) and VALUE 0..hi."""

    def parse(text: str) -> tuple[int, int]:
        servo, sep, value = text.partition("=")
        if not sep or not value.isdigit() or not 0 <= int(value) <= hi:
            raise argparse.ArgumentTypeError(f"{text}: need N={what}, N 1..3, {what} 0..{hi}")
        return _servo(servo), int(value)

    return parse


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        allow_abbrev=False,
        prog="python -m mcu_emulator",
        description="Emulated STM32 arm board: BaCa frames on a UART, three AX-12A, an EPM.",
    )
    p.add_argument("--device", help="attach to this device instead of opening a pty")
    p.add_argument("--link", help="keep a symlink to the pty at this path")
    p.add_argument("--baud", type=int, default=115200, help="companion UART baud (default 115200)")
    p.add_argument("--status-hz", type=float, default=20.0, help="STATUS rate (default 20)")
    p.add_argument("--servo-bus", metavar="pty|PATH", help="expose the servo bus on a pty or PATH")
    p.add_argument("--start-parked", action="store_true", help="servos start at the park pose")
    p.add_argument(
        "--firmware",
        choices=("native", "binary"),
        default="native",
        help="native: the firmware core compiled for this machine (default); binary: the "
        "cross-built firmware/build/firmware.elf executed on an emulated STM32F042",
    )
    p.add_argument(
        "--clock-error",
        type=float,
        default=0.0,
        metavar="PCT",
        help="with --firmware binary: the chip's oscillators off by PCT per cent",
    )
    p.add_argument(
        "--state",
        metavar="FILE",
        help="keep the flash, the magnet and the servo horns in FILE across restarts",
    )
    f = p.add_argument_group("faults")
    f.add_argument("--drop-rate", type=_rate, default=0.0, help="drop sent bytes at this rate")
    f.add_argument("--corrupt-rate", type=_rate, default=0.0, help="corrupt sent bytes at a rate")
    f.add_argument("--rx-drop-rate", type=_rate, default=0.0, help="drop received bytes")
    f.add_argument("--rx-corrupt-rate", type=_rate, default=0.0, help="corrupt received bytes")
    f.add_argument("--seed", type=int, default=0, help="fault random seed")
    f.add_argument("--delay-ms", type=float, default=0.0, help="delay every sent byte (ms)")
    f.add_argument("--silent-servo", type=_servo, action="append", default=[], metavar="N")
    f.add_argument("--stall-servo", type=_servo, action="append", default=[], metavar="N")
    f.add_argument("--overload-servo", type=_servo, action="append", default=[], metavar="N")
    f.add_argument(
        "--servo-id",
        type=_assignment("ID", 253),
        action="append",
        default=[],
        metavar="N=ID",
        help="servo N answers to ID (a servo set up with the wrong id)",
    )
    f.add_argument(
        "--servo-model",
        type=_assignment("MODEL", 0xFFFF),
        action="append",
        default=[],
        metavar="N=MODEL",
        help="servo N reports Model Number MODEL (another servo than an AX-12A, 12; AX-18A: 18)",
    )
    f.add_argument(
        "--lose-info-requests",
        action="store_true",
        help="every INFO_REQUEST the companion sends is lost on the line (the board never answers)",
    )
    f.add_argument("--brownout-every", type=float, metavar="S", help="reset the board every S s")
    f.add_argument("--vanish-every", type=float, metavar="S", help="the device vanishes every S s")
    f.add_argument("--vanish-for", type=float, default=1.0, metavar="S", help="for S s (1)")
    return p


def build(args: argparse.Namespace) -> EmulatedBoard:
    """An EmulatedBoard as the arguments describe it (not started).

    With ``--state`` and a state file from an earlier run, the board starts as that run left it
    (flash, magnet, servo horns); ``--start-parked`` applies only without one.
    """
    config = FirmwareConfig.for_arm(status_hz=args.status_hz)
    kept = state_file.load(Path(args.state)) if args.state else None
    start: dict[str, Any] = (
        kept.model_arguments()
        if kept is not None
        else {"start_ticks": config.park_ticks if args.start_parked else (512, 512, 512)}
    )
    model = BoardModel(
        config=config,
        baud_bps=float(args.baud),
        tx_faults=LineFaults(args.drop_rate, args.corrupt_rate, args.seed),
        rx_faults=LineFaults(args.rx_drop_rate, args.rx_corrupt_rate, args.seed + 1),
        firmware_kind=args.firmware,
        clock_error=args.clock_error / 100.0,
        **start,
    )
    model.latency_s = args.delay_ms / 1000.0
    for i in args.silent_servo:
        model.servos[i].silent = True
    for i in args.stall_servo:
        model.servos[i].stalled = True
    for i in args.overload_servo:
        model.servos[i].overload = True
    for i, ident in args.servo_id:
        model.servos[i].table[Addr.ID] = ident
    for i, number in args.servo_model:
        model.servos[i].set_model_number(number)
    board = EmulatedBoard(
        device=args.device,
        link=args.link,
        baud=float(args.baud),
        servo_bus=args.servo_bus,
        model=model,
    )
    board.lose_info_requests = args.lose_info_requests
    return board


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        board = build(args)
    except ValueError as exc:
        print(f"python -m mcu_emulator: error: --state {args.state}: {exc}", file=sys.stderr)
        return 2
    except (RuntimeError, OSError) as exc:  # the firmware core could not be built or loaded
        print(f"python -m mcu_emulator: error: {exc}", file=sys.stderr)
        return 2
    print(board.path, flush=True)
    if board.servo_bus_path:
        print(f"servo bus: {board.servo_bus_path}", file=sys.stderr, flush=True)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    signal.signal(signal.SIGINT, lambda *_: done.set())
    board.start()
    next_brownout = time.monotonic() + (args.brownout_every or float("inf"))
    next_vanish = time.monotonic() + (args.vanish_every or float("inf"))
    saved: state_file.BoardState | None = None
    try:
        while not done.wait(0.05):
            now = time.monotonic()
            if args.state:
                with board.lock:
                    state = state_file.BoardState.of(board.model)
                if state != saved:
                    state_file.save(Path(args.state), state)
                    saved = state
            if board.error is not None:
                print(f"emulator stopped: {board.error!r}", file=sys.stderr)
                return 1
            if now >= next_brownout:
                board.brownout()
                next_brownout = now + args.brownout_every
            if now >= next_vanish:
                board.vanish()
                done.wait(args.vanish_for)
                board.reappear()
                next_vanish = time.monotonic() + args.vanish_every
    finally:
        board.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
