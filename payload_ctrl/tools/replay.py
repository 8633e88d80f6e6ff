"""``payload-ctrl replay STEM|DIR``: run a recording (STEM.tlog, STEM.board) through the controller.

Compares what the replayed controller decided (board commands, command answers) with what was
recorded and explains the first difference: when, the input that caused it, recorded against
reproduced, and the reason the replay gave. With the configuration of the flight the two agree;
with a changed one (``--config``) the difference shows what it would have done instead. Without a
.board file (an autopilot's own log) the emulated board stands in, and ``--targets`` adds
ground-station moves from a CSV or JSON file. ``--out DIR`` writes the review (CSV, plots, text
and one HTML page). A directory of flights is replayed in parallel processes into one table.

Exit status: 0 the same decisions, 1 they differ, 2 a log that cannot be read (the error says
where and what), never a pass.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Any

from payload_ctrl.app.recording import LogError
from payload_ctrl.app.replay import ReplayOptions, replay
from payload_ctrl.app.replay_result import ReplayResult, seen_text
from payload_ctrl.config import Config
from payload_ctrl.extras import require_extra
from payload_ctrl.tools.args import number, output_directory, readable_file, recording_stem


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``replay`` sub-command's options."""
    parser.add_argument(
        "stem",
        type=recording_stem,
        help="recording path without suffix (STEM.tlog, STEM.board), or a folder of them",
    )
    parser.add_argument("--json", action="store_true", help="one JSON summary on stdout")
    parser.add_argument(
        "--out",
        metavar="DIR",
        type=output_directory,
        help="write the review (CSV, plots, HTML) here",
    )
    parser.add_argument(
        "--targets",
        metavar="FILE",
        type=readable_file,
        help="CSV or JSON of time_s, x, y, z, frame (and magnet): moves a ground station sends",
    )
    parser.add_argument(
        "--allow-truncated",
        action="store_true",
        help="replay the whole records of a log cut short (a power loss) instead of refusing it",
    )
    parser.add_argument(
        "--emulate-board",
        action="store_true",
        help="close the loop with the emulated board instead of the recorded one (no comparison)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument(
        "--jobs",
        type=_jobs,
        default=0,
        help="parallel processes for a folder (0: one per CPU)",
    )


def _jobs(text: str) -> int:
    """0 (one per CPU) or a number of worker processes."""
    value = number(0, 256)(text)
    if value != int(value):
        raise argparse.ArgumentTypeError(f"{text} is not a whole number")
    return int(value)


def run(args: argparse.Namespace, config: Config) -> int:
    """Replay and print the comparison; 0 the same, 1 different, 2 an unreadable log."""
    # the replayed controller's own warnings are its decisions, in the summary; errors still show
    logger = logging.getLogger("payload_ctrl")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        return _run(args, config)
    finally:
        logger.setLevel(level)


def _run(args: argparse.Namespace, config: Config) -> int:
    stem: Path = args.stem
    if stem.is_dir():
        from payload_ctrl.tools.fleet import replay_fleet

        return replay_fleet(stem, args, config)
    result, review = replay_one(stem, args, config, progress=not args.quiet and not args.json)
    summary = result.summary()
    if review is not None:
        summary["review"] = review
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_summary(summary))
    return 0 if result.same else 1


def replay_one(
    stem: Path, args: argparse.Namespace, config: Config, *, progress: bool
) -> tuple[ReplayResult, str | None]:
    """Replay ``stem`` with the command line's options; the review's index page when ``--out``."""
    options = ReplayOptions(emulate_board=args.emulate_board)
    if args.allow_truncated:
        options.on_truncated = lambda error: None
    if args.targets:
        from payload_ctrl.app.targets import load_targets, target_packets

        options.extra_inputs = target_packets(
            load_targets(Path(args.targets)), stem.with_suffix(".tlog"), config
        )
    collector = None
    if args.out:
        require_extra("review", "payload-ctrl replay --out")
        from payload_ctrl.app.review import ReviewCollector

        collector = ReviewCollector(config)
        options.listeners.append(collector)
    bar = _progress_bar(stem, progress)
    if bar is not None:
        options.on_progress = bar
    try:
        result = replay(stem, config, options)
    finally:
        if bar is not None:
            bar.close()
    review = None
    if collector is not None:
        from payload_ctrl.app.review import write_review

        review = str(write_review(Path(args.out), stem, collector, result))
    return result, review


class _Bar:
    """tqdm over the .tlog's bytes (only on a terminal)."""

    def __init__(self, bar: Any) -> None:
        self._bar = bar

    def __call__(self, done: int, total: int) -> None:
        self._bar.total = total
        self._bar.update(done - self._bar.n)

    def close(self) -> None:
        self._bar.close()


def _progress_bar(stem: Path, wanted: bool) -> _Bar | None:
    if not wanted or not sys.stderr.isatty():
        return None
    require_extra("review", "payload-ctrl replay's progress bar (none with --quiet)")
    from tqdm import tqdm

    return _Bar(tqdm(desc=stem.name, unit="B", unit_scale=True, leave=False, file=sys.stderr))


def format_summary(summary: dict[str, Any]) -> str:
    """The summary as lines for people: the verdict and its explanation first."""
    lines = []
    n = summary["divergences"]
    if summary["emulated_board"]:
        lines.append("what-if: the emulated board stood in for the recorded one (nothing compared)")
    elif n == 0:
        lines.append("same decisions as recorded")
    else:
        lines.append(f"{n} difference{'s' if n != 1 else ''} from the recording; the first:")
    first = summary["first_divergence"]
    if first is not None:
        for key in (
            "time_s",
            "stream",
            "kind",
            "recorded",
            "reproduced",
            "cause",
            "recorded_answer",
            "reproduced_outcome",
            "reason",
            "recorded_texts",
        ):
            if key in first and first[key] is not None:
                lines.append(f"  {key:>18}: {first[key]}")
    b, a = summary["board_commands"], summary["command_answers"]
    lines.append(
        f"board commands: {b['recorded']} recorded ({b['recorded_resends']} re-sent, "
        f"{b['recorded_pings']} pings not compared), {b['reproduced']} reproduced "
        f"({b['reproduced_resends']} re-sent), {b['matched']} the same"
    )
    lines.append(
        f"command answers: {a['recorded']} recorded, {a['reproduced']} reproduced, "
        f"{a['matched']} the same"
    )
    lines.append(
        f"inputs: {summary['mavlink_inputs']} MAVLink packets, {summary['board_reports']} board "
        f"reports over {summary['duration_s']:.1f} s; {summary['own_packets']} packets of the arm "
        f"(ids {summary['own_ids']}) were outputs"
    )
    held = seen_text(summary.get("seen", {}))
    if held:
        lines.append(f"the recording held: {held}")
    if summary["board_drops"] or summary["mavlink_drops"]:
        lines.append(f"drops: board {summary['board_drops']}, MAVLink {summary['mavlink_drops']}")
    for note in summary["notes"]:
        lines.append(f"note: {note}")
    if summary.get("review"):
        lines.append(f"review: {summary['review']}")
    return "\n".join(lines)


__all__ = ["LogError", "add_arguments", "format_summary", "replay_one", "run"]
