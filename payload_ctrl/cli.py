"""``payload-ctrl``: the command line. Each sub-command lives in ``payload_ctrl.tools``.

Exit status: 0 success, 1 a request had no valid solution, 2 bad input (one line on stderr
naming the flag or key and why; nothing started or changed), 3 an internal error (one line on
stderr; never a traceback). ``check``: 0 every check passed, 1 a warning, 2 a failure.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from payload_ctrl import __version__
from payload_ctrl.tools import native
from payload_ctrl.tools.args import EXIT_BAD_INPUT, Parser, readable_file

# The sub-commands (and through them the generated dialect, about a second) are imported in
# ``build_parser`` and ``main``, after a replay has been handed to the compiled copy: the child
# imports its own, so the parent need not.

EXIT_INTERNAL = 3


def build_parser() -> argparse.ArgumentParser:
    """The whole command line."""
    from payload_ctrl.ground import teleop
    from payload_ctrl.tools import calibrate, check, demo, dialect, replay, run, solve, workspace

    parser = Parser(prog="payload-ctrl", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"payload-ctrl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    commands = {
        "check": (check.add_arguments, "preflight: board, servos, MAVLink, files (read-only)"),
        "calibrate": (calibrate.add_arguments, "set each joint's zero tick and direction"),
        "solve": (solve.add_arguments, "the decision a live move would take for a target, and why"),
        "workspace": (workspace.add_arguments, "plot the allowed, reachable workspace"),
        "config": (_config_arguments, "print the effective configuration"),
        "run": (run.add_arguments, "run the controller on a MAVLink link and the board"),
        "demo": (demo.add_arguments, "the whole system with an emulated board and vehicle"),
        "replay": (replay.add_arguments, "run a recording through the controller, offline"),
        "dialect": (dialect.add_arguments, "where MAVLink tools find the dialect (--install)"),
        "teleop": (teleop.add_arguments, "jog the arm from the keyboard (a terminal UI)"),
    }
    for name, (add, text) in commands.items():
        command = sub.add_parser(name, help=text)
        command.add_argument(
            "--config", metavar="FILE", type=readable_file, help="TOML configuration file"
        )
        add(command)
    return parser


def _config_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--dump", action="store_true", required=True, help="print it as TOML (defaults + file)"
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``payload-ctrl`` console script."""
    words = sys.argv[1:] if argv is None else list(argv)
    why = ""
    if words[:1] == ["replay"]:
        use, why = native.choose()
        if use:  # the same sources, compiled: a child with the copy first on its path
            return native.run_native(words)
    args = build_parser().parse_args(words)
    return _command(args, why)


def _command(args: argparse.Namespace, why: str = "") -> int:
    """Run the parsed command (``why``: why a replay does not use the compiled copy)."""
    from payload_ctrl.config import load_config
    from payload_ctrl.config_cli import config_dump_main
    from payload_ctrl.errors import PayloadCtrlError
    from payload_ctrl.ground import teleop
    from payload_ctrl.tools import calibrate, check, demo, dialect, replay, run, solve, workspace

    path: Path | None = args.config
    if args.command == "config":
        return config_dump_main(None if path is None else str(path))
    if args.command == "dialect":
        return dialect.run(args)
    try:
        if args.command == "teleop":
            return teleop.run(args)
        if args.command == "check":  # a refused configuration is one of its findings
            return check.run(args, path, sys.stdout)
        config = load_config(path)
        if args.command == "solve":
            return solve.run(args, solve.context_of(config), sys.stdin, sys.stdout)
        if args.command == "workspace":
            return workspace.run(args, config.to_arm_model(), config.to_work_region())
        if args.command == "replay":
            if why:
                print(f"payload-ctrl replay: {why}", file=sys.stderr)
            elif native.running_native():
                print("payload-ctrl replay: the compiled copy (make native)", file=sys.stderr)
            return replay.run(args, config)
        if args.command == "demo":
            return demo.run(args, path)
        if args.command == "calibrate":
            return calibrate.run(args, path, sys.stdin, sys.stdout)
        if args.command == "run":
            return run.run(args, config, path)
    except PayloadCtrlError as exc:
        print(f"payload-ctrl {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # the promise is: never a traceback
        print(f"payload-ctrl: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_INTERNAL
    raise AssertionError(f"unhandled command {args.command}")


if __name__ == "__main__":
    sys.exit(main())
