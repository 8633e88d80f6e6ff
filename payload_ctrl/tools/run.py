"""``payload-ctrl run``: the controller process on a MAVLink link and the board's serial port.

SIGINT and SIGTERM stop it cleanly: the recording is flushed, the links closed, and nothing is
sent to the board (the magnet is left as it is).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from payload_ctrl.app.logs import setup_logging
from payload_ctrl.app.ports import AnchoredClock, Endpoints
from payload_ctrl.app.process import PayloadProcess
from payload_ctrl.app.writable import check_output_stem
from payload_ctrl.board.link import open_failure_hint
from payload_ctrl.config import Config
from payload_ctrl.errors import ConfigError, InvalidInputError, PortOpenError
from payload_ctrl.mavlink.url import check_mavlink_url
from payload_ctrl.tools.args import board_url, check_board_url, mavlink_url, output_stem
from payload_ctrl.tools.stopping import stop_on_signals


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``run`` sub-command's options (each overrides the configuration file's)."""
    parser.add_argument(
        "--mavlink", metavar="URL", type=mavlink_url, help="pymavlink connection string"
    )
    parser.add_argument(
        "--board", metavar="URL", type=board_url, help="board serial device or pyserial URL"
    )
    parser.add_argument(
        "--log",
        metavar="STEM",
        type=output_stem,
        help="record into STEM.tlog and STEM.board ('' = off)",
    )
    parser.add_argument("--verbose", action="store_true", help="debug logging")
    parser.add_argument("--json-log", action="store_true", help="log as JSON lines")


def run(args: argparse.Namespace, config: Config, config_path: Path | None) -> int:
    """Run until a signal; returns 0. Raises InvalidInputError for an unusable setting."""
    endpoints = endpoints_of(config, args.mavlink, args.board, args.log)
    setup_logging(
        "debug" if args.verbose else config.log.verbosity, args.json_log or config.log.json_lines
    )
    try:
        process = PayloadProcess(config, config_path, endpoints, clock=AnchoredClock())
    except PortOpenError as exc:  # the MAVLink port did not open
        cause = exc.__cause__
        if isinstance(cause, OSError):
            raise ConfigError(
                f"{exc}; {open_failure_hint(cause, 'mavlink.url (--mavlink)')}"
            ) from exc
        raise
    process.run(stop_on_signals())
    return 0


def endpoints_of(
    config: Config, mavlink: str | None, board: str | None, log_stem: str | None
) -> Endpoints:
    """The flags (None: not given) over the configuration's links and recording, each checked
    as its flag is; an unusable configuration value raises InvalidInputError naming its key."""
    if log_stem is None:
        log_stem = _checked("log.tlog_path", check_output_stem, config.log.tlog_path)
    return Endpoints(
        mavlink_url=mavlink or _checked("mavlink.url", check_mavlink_url, config.mavlink.url),
        board_url=board or _checked("board.url", check_board_url, config.board.url),
        log_stem=Path(log_stem).with_suffix("") if log_stem else None,
    )


def _checked(key: str, check: Callable[[str], str], value: str) -> str:
    try:
        return check(value)
    except InvalidInputError as exc:
        raise InvalidInputError(f"{key}: {exc}") from None
