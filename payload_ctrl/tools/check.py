"""``payload-ctrl check``: preflight, read-only and safe on the ground.

Checks the configuration, the board (link, servos, supply, magnet), MAVLink (the autopilot's
heartbeat, its attitude stream, a ground station) and the files (recording directory, signing
key); prints a table of pass / warn / fail with what to do, or one JSON document (``--json``).
Beside a running controller that holds the board's port (the service) it leaves the port and the
controller's MAVLink port alone and reads the controller's own state over MAVLink instead
(``payload_ctrl.app.preflight.service``).
Exit status: 0 every check passed, 1 a warning, 2 a failure (or bad input).
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import TextIO

from payload_ctrl.app.preflight import (
    CheckVerdict,
    Finding,
    MavlinkListener,
    RunningController,
    controllers_holding,
    exit_status,
    judge_board,
    judge_files,
    judge_mavlink,
    observe_board,
    observe_mavlink,
)
from payload_ctrl.app.preflight.service import (
    STOP_FIRST,
    ServiceListener,
    client_url,
    controller_url,
    judge_service,
    listen_all,
)
from payload_ctrl.config import Config, load_config
from payload_ctrl.errors import PayloadCtrlError
from payload_ctrl.tools.args import add_link_arguments, number
from payload_ctrl.tools.run import endpoints_of


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``check`` sub-command's options."""
    add_link_arguments(parser, listen_default_s=3.0)
    parser.add_argument(
        "--board-timeout-s",
        type=number(0.1, 10.0, "s"),
        default=1.0,
        help="how long to wait for the board's STATUS (s)",
    )
    parser.add_argument("--no-mavlink", action="store_true", help="skip the MAVLink checks")
    parser.add_argument("--json", action="store_true", help="one JSON document on stdout")


def preflight(args: argparse.Namespace, config_path: Path | None) -> list[Finding]:
    """Every finding, in the table's order."""
    try:
        config = load_config(config_path)
        endpoints = endpoints_of(config, args.mavlink, args.board, "")
    except PayloadCtrlError as exc:
        return [
            Finding(
                "configuration",
                CheckVerdict.FAIL,
                " ".join(str(exc).split()),
                "fix the key named; `payload-ctrl config --dump --config FILE` checks a file",
            )
        ]
    findings = [_config_finding(config_path)]
    running = controllers_holding(endpoints.board_url)
    if running:
        findings += _beside(running[0], args, config)
    else:
        board = observe_board(endpoints.board_url, config.board.baud, args.board_timeout_s)
        findings += judge_board(board, config)
        if args.no_mavlink:
            findings.append(Finding("MAVLink", CheckVerdict.SKIP, "--no-mavlink"))
        else:
            heard = observe_mavlink(endpoints.mavlink_url, args.listen_s, config.mavlink.compid)
            findings += judge_mavlink(heard, config)
    findings += judge_files(config)
    return findings


def _beside(running: RunningController, args: argparse.Namespace, config: Config) -> list[Finding]:
    """The findings beside a running controller: the board's and the arm's from the controller
    itself (over MAVLink, at the port it listens on), and the MAVLink checks at ``--mavlink``
    only (its own port is never opened: a second listener would take its packets)."""
    own = controller_url(running, config)
    reach = client_url(own) or args.mavlink
    if reach is None:
        return [
            Finding(
                "controller",
                CheckVerdict.FAIL,
                f"PID {running.pid} holds the board and connects out ({own}): no port of its"
                " own to ask it at",
                "give --mavlink URL where its messages are heard (the router's ground-station"
                f" port), or {STOP_FIRST}",
            )
        ]
    service = ServiceListener(reach, config.mavlink.compid)
    others: MavlinkListener | None = None
    if args.mavlink and args.mavlink != reach and not args.no_mavlink:
        others = MavlinkListener(args.mavlink, config.mavlink.compid)
    try:
        listen_all([service] if others is None else [service, others], args.listen_s)
    finally:
        service.close()
        if others is not None:
            others.close()
    findings = judge_service(service.service, running)
    if args.no_mavlink:
        findings.append(Finding("MAVLink", CheckVerdict.SKIP, "--no-mavlink"))
    elif others is not None:
        findings += judge_mavlink(others.seen, config)
    elif args.mavlink:
        findings += judge_mavlink(service.seen, config)
    else:
        findings.append(
            Finding(
                "autopilot",
                CheckVerdict.SKIP,
                f"not listened to: {own} is the running controller's port",
                "give --mavlink URL of another port (the router's) to check the autopilot and a"
                " ground station there",
            )
        )
    return findings


def _config_finding(path: Path | None) -> Finding:
    where = "the defaults (no --config)" if path is None else f"{path}"
    return Finding("configuration", CheckVerdict.PASS, f"{where}: valid")


def run(args: argparse.Namespace, config_path: Path | None, stdout: TextIO) -> int:
    """Run the checks, print them; the exit status (0 pass, 1 warn, 2 fail)."""
    logging.getLogger("payload_ctrl").setLevel(logging.ERROR)  # the table says it all
    findings = preflight(args, config_path)
    status = exit_status(findings)
    if args.json:
        doc = {
            "status": status,
            "findings": [
                {"check": f.check, "verdict": f.verdict.value, "detail": f.detail, "todo": f.todo}
                for f in findings
            ],
        }
        stdout.write(json.dumps(doc) + "\n")
    else:
        stdout.write(format_table(findings) + "\n")
    return status


def format_table(findings: list[Finding]) -> str:
    """One line a finding (verdict, check, what was seen), with what to do under it."""
    width = max(len(f.check) for f in findings)
    lines = []
    for f in findings:
        lines.append(f"{f.verdict.value.upper():<4}  {f.check:<{width}}  {f.detail}")
        if f.todo and f.verdict is not CheckVerdict.PASS:
            lines.append(f"{'':<4}  {'':<{width}}  -> {f.todo}")
    counts = {v: sum(f.verdict is v for f in findings) for v in CheckVerdict}
    lines.append(
        f"\n{counts[CheckVerdict.PASS]} passed, {counts[CheckVerdict.WARN]} warnings,"
        f" {counts[CheckVerdict.FAIL]} failed, {counts[CheckVerdict.SKIP]} skipped"
    )
    return "\n".join(lines)
