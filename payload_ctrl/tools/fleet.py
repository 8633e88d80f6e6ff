"""Replay of a folder of flights: one process per flight (up to ``--jobs``), one summary table.

Each flight (every ``*.tlog`` under the folder, with its ``.board`` when there is one) is replayed
by ``payload_ctrl.tools.replay.replay_one`` in a worker process, exactly as ``payload-ctrl replay
STEM`` would; a flight that cannot be read is a row with its error, not the end of the batch.
The table goes to stdout (or JSON lines with ``--json``) and, with ``--out DIR``, to
``DIR/fleet.csv`` beside each flight's review in ``DIR/<flight>/`` (``sub_flight`` for
``sub/flight``). Each row says what the recording held that a replay has to take into account
(``seen``: several runs, runs cut short, stalls, wall clock steps, claimants to the arm's ids,
runs recorded before the loop's passes were kept).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from payload_ctrl.app.replay_result import seen_text
from payload_ctrl.config import Config, load_config
from payload_ctrl.errors import PayloadCtrlError

COLUMNS = (
    "flight",
    "verdict",
    "divergences",
    "first_time_s",
    "first_difference",
    "reason",
    "duration_s",
    "mavlink_inputs",
    "board_reports",
    "board_commands",
    "seen",
    "error",
)


def flights(folder: Path) -> list[Path]:
    """The recording stems under ``folder``, sorted."""
    return sorted(p.with_suffix("") for p in folder.rglob("*.tlog"))


def _row(stem: Path, name: str, args: argparse.Namespace) -> dict[str, Any]:
    """Replay one flight (in a worker process); its row of the table (``name``: its review's
    folder under ``--out``)."""
    import logging

    from payload_ctrl.tools.replay import replay_one

    logging.getLogger("payload_ctrl").setLevel(logging.ERROR)
    row: dict[str, Any] = dict.fromkeys(COLUMNS, "")
    row["flight"] = str(stem)
    try:
        config = load_config(args.config)
        one = argparse.Namespace(**vars(args))
        if args.out:
            one.out = str(Path(args.out) / name)
        result, _ = replay_one(stem, one, config, progress=False)
    except PayloadCtrlError as exc:
        row.update(verdict="unreadable", error=str(exc))
        return row
    first = result.first_divergence or {}
    row.update(
        verdict="what-if" if result.emulated_board else "same" if result.same else "differs",
        divergences=result.divergences,
        first_time_s=first.get("time_s", ""),
        first_difference=first.get("recorded") or first.get("reproduced") or "",
        reason=first.get("reason", ""),
        duration_s=round(result.duration_s, 1),
        mavlink_inputs=result.mavlink_inputs,
        board_reports=result.board_reports,
        board_commands=f"{result.board['recorded']}/{result.board['reproduced']}",
        seen=seen_text(result.seen),
    )
    return row


def replay_fleet(folder: Path, args: argparse.Namespace, config: Config) -> int:
    """Replay every flight under ``folder`` in parallel; 2 if any was unreadable, 1 if any
    differs, else 0."""
    del config  # each worker loads it from args.config: a Config need not cross processes
    stems = flights(folder)
    if not stems:
        raise PayloadCtrlError(f"no .tlog under {folder}")
    jobs = args.jobs or os.cpu_count() or 1
    with ProcessPoolExecutor(max_workers=min(jobs, len(stems))) as pool:
        names = ["_".join(stem.relative_to(folder).parts) for stem in stems]
        rows = list(pool.map(_row, stems, names, [args] * len(stems)))
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "fleet.csv", "w", newline="", encoding="utf-8") as f:
            writer = csv.DictWriter(f, COLUMNS)
            writer.writeheader()
            writer.writerows(rows)
    if args.json:
        for row in rows:
            print(json.dumps(row))
    else:
        print(format_table(rows))
    verdicts = {row["verdict"] for row in rows}
    return 2 if "unreadable" in verdicts else 1 if "differs" in verdicts else 0


def format_table(rows: list[dict[str, Any]]) -> str:
    """The table for people: one line a flight, then the errors in full."""
    shown = (
        "flight",
        "verdict",
        "divergences",
        "first_time_s",
        "duration_s",
        "board_commands",
        "seen",
    )
    cells = [[str(row[c]) for c in shown] for row in rows]
    widths = [max(len(c), *(len(r[i]) for r in cells)) for i, c in enumerate(shown)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(shown, widths, strict=True))]
    lines += ["  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)) for r in cells]
    lines += [f"{row['flight']}: {row['error']}" for row in rows if row["error"]]
    lines += [
        f"{row['flight']}: first difference at {row['first_time_s']} s: {row['first_difference']}"
        + (f" ({row['reason']})" if row["reason"] else "")
        for row in rows
        if row["verdict"] == "differs"
    ]
    return "\n".join(lines)
