"""``payload-ctrl replay STEM``: run a recording (STEM.tlog, STEM.board) through the controller.

Prints what the replayed controller sent the board next to what was recorded. With the
configuration of the flight the two agree up to the loop's timing; with a changed one (``--config``)
the differences show what it would have done instead.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from payload_ctrl.app.replay import replay
from payload_ctrl.config import Config
from payload_ctrl.tools.args import recording_stem


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``replay`` sub-command's options."""
    parser.add_argument(
        "stem",
        type=recording_stem,
        help="recording path without suffix (STEM.tlog, STEM.board)",
    )
    parser.add_argument("--json", action="store_true", help="one JSON summary on stdout")


def run(args: argparse.Namespace, config: Config) -> int:
    """Replay and print the comparison; 0 when the goal sequences agree, 1 when not."""
    stem: Path = args.stem
    logging.getLogger("payload_ctrl").setLevel(logging.WARNING)
    result = replay(stem, config)
    replayed = result.goal_summary(result.replayed_commands)
    recorded = result.goal_summary(result.recorded_commands)
    same = replayed == recorded
    first_difference = next(
        (i for i, (a, b) in enumerate(zip(replayed, recorded, strict=False)) if a != b),
        None if len(replayed) == len(recorded) else min(len(replayed), len(recorded)),
    )
    summary = {
        "mavlink_inputs": result.inputs_mavlink,
        "board_reports": result.inputs_board,
        "recorded_board_commands": len(recorded),
        "replayed_board_commands": len(replayed),
        "same_commands": same,
        "first_difference": first_difference,
        "mavlink_sent": result.replayed_mavlink,
    }
    if args.json:
        print(json.dumps(summary))
    else:
        for key, value in summary.items():
            print(f"{key:>24}: {value}")
    return 0 if same else 1
