"""``payload-ctrl run``: the controller process on a MAVLink link and the board's serial port.

SIGINT and SIGTERM stop it cleanly: the recording is flushed, the links closed, and nothing is
sent to the board (the magnet is left as it is).
"""

from __future__ import annotations

import argparse
import signal
from pathlib import Path

from payload_ctrl.app.logs import setup_logging
from payload_ctrl.app.process import Endpoints, PayloadProcess
from payload_ctrl.config import Config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``run`` sub-command's options (each overrides the configuration file's)."""
    parser.add_argument("--mavlink", metavar="URL", help="pymavlink connection string")
    parser.add_argument("--board", metavar="URL", help="board serial device or pyserial URL")
    parser.add_argument(
        "--log", metavar="STEM", help="record into STEM.tlog and STEM.board ('' = off)"
    )
    parser.add_argument("--verbose", action="store_true", help="debug logging")
    parser.add_argument("--json-log", action="store_true", help="log as JSON lines")


def run(args: argparse.Namespace, config: Config, config_path: Path | None) -> int:
    """Run until a signal; returns 0."""
    setup_logging(
        "debug" if args.verbose else config.log.verbosity, args.json_log or config.log.json_lines
    )
    log_arg = args.log if args.log is not None else config.log.tlog_path
    stem = Path(log_arg).with_suffix("") if log_arg else None
    endpoints = Endpoints(
        mavlink_url=args.mavlink or config.mavlink.url,
        board_url=args.board or config.board.url,
        log_stem=stem,
    )
    process = PayloadProcess(config, config_path, endpoints)
    stopping = False

    def on_signal(signum: int, frame: object) -> None:
        nonlocal stopping
        stopping = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    process.run(lambda: stopping)
    return 0
