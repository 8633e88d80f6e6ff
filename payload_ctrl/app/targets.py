"""A targets file for what-if replays of autopilot logs: the moves a ground station would send.

CSV (a header row) or JSON (a list of objects), with the keys::

    time_s   seconds since the log's first record
    x, y, z  the point (m) in ``frame``
    frame    body | level | local_ned (or the MAVLink numbers 12 | 20 | 1)
    magnet   keep | grab | release (optional, default keep)

Each row becomes a COMMAND_LONG MAV_CMD_PAYLOAD_MOVE from a ground station (255/190) to the
configured arm, at its time; control is taken (MAV_CMD_PAYLOAD_CONTROL) 0.2 s before the first.
A bad row is refused with its line (CSV) or index (JSON) and the reason; nothing is replayed.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.recording import iter_tlog
from payload_ctrl.config import Config
from payload_ctrl.core.events import MagnetAction, TargetFrame
from payload_ctrl.errors import InvalidInputError
from payload_ctrl.mavlink.ids import (
    FRAME_BY_NUMBER,
    MAV_CMD_PAYLOAD_CONTROL,
    MAV_CMD_PAYLOAD_MOVE,
)

GROUND_STATION = (255, 190)
"""The sender the targets' commands come from (a ground station's usual ids)."""
CONTROL_LEAD_S = 0.2
"""Control is taken this long before the first move."""
_NUMBER_OF_FRAME = {frame: number for number, frame in FRAME_BY_NUMBER.items()}


@dataclass(frozen=True, slots=True)
class Target:
    """One move: when (s since the log's start), where (m) and in which frame, then the magnet."""

    time_s: float
    position_m: tuple[float, float, float]
    frame: TargetFrame
    magnet: MagnetAction = MagnetAction.KEEP


def _frame(text: str) -> TargetFrame:
    t = text.strip().lower()
    for frame in TargetFrame:
        if t == frame.value or t == frame.name.lower():
            return frame
    if t.isdigit() and int(t) in FRAME_BY_NUMBER:
        return FRAME_BY_NUMBER[int(t)]
    raise InvalidInputError(f"frame {text!r}: need body, level or local_ned (12, 20, 1)")


def _magnet(text: str) -> MagnetAction:
    t = text.strip().upper() or "KEEP"
    try:
        return MagnetAction[t]
    except KeyError:
        raise InvalidInputError(f"magnet {text!r}: need keep, grab or release") from None


def _number(row: dict[str, object], key: str) -> float:
    if key not in row or row[key] in (None, ""):
        raise InvalidInputError(f"no {key}")
    try:
        value = float(str(row[key]))
    except ValueError:
        raise InvalidInputError(f"{key} = {row[key]!r} is not a number") from None
    if not math.isfinite(value):
        raise InvalidInputError(f"{key} = {value} is not finite")
    return value


def _target(row: dict[str, object]) -> Target:
    return Target(
        _number(row, "time_s"),
        (_number(row, "x"), _number(row, "y"), _number(row, "z")),
        _frame(str(row.get("frame", "level"))),
        _magnet(str(row.get("magnet", "") or "")),
    )


def load_targets(path: Path) -> list[Target]:
    """The targets of a CSV or JSON file, by time; InvalidInputError names the bad row."""
    if not path.is_file():
        raise InvalidInputError(f"no targets file at {path}")
    text = path.read_text(encoding="utf-8")
    targets: list[Target] = []
    if path.suffix.lower() == ".json":
        try:
            rows = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InvalidInputError(f"{path}: not JSON ({exc})") from None
        if not isinstance(rows, list):
            raise InvalidInputError(f"{path}: need a list of targets")
        for i, row in enumerate(rows):
            try:
                if not isinstance(row, dict):
                    raise InvalidInputError("not an object")
                targets.append(_target(row))
            except InvalidInputError as exc:
                raise InvalidInputError(f"{path}: target {i}: {exc}") from None
    else:
        reader = csv.DictReader(text.splitlines())
        for row in reader:
            try:
                targets.append(_target({k.strip(): v for k, v in row.items() if k}))
            except InvalidInputError as exc:
                raise InvalidInputError(f"{path}: line {reader.line_num}: {exc}") from None
    if not targets:
        raise InvalidInputError(f"{path}: no targets in it")
    return sorted(targets, key=lambda t: t.time_s)


def target_packets(targets: list[Target], tlog: Path, config: Config) -> list[tuple[float, bytes]]:
    """The ground station's packets for ``targets`` (Unix s, packet), timed from the log's
    first record."""
    first = next(iter_tlog(tlog, on_truncated=lambda e: None), None)
    if first is None:
        return []
    start_s = first[0] / 1e6
    gcs = dialect.MAVLink(None, srcSystem=GROUND_STATION[0], srcComponent=GROUND_STATION[1])
    compid = config.mavlink.compid
    take = dialect.MAVLink_command_long_message(
        0, compid, MAV_CMD_PAYLOAD_CONTROL, 0, 1, 0, 0, 0, 0, 0, 0
    )
    out = [(start_s + max(0.0, targets[0].time_s - CONTROL_LEAD_S), bytes(take.pack(gcs)))]
    for t in targets:
        x, y, z = t.position_m
        move = dialect.MAVLink_command_long_message(
            0, compid, MAV_CMD_PAYLOAD_MOVE, 0, _NUMBER_OF_FRAME[t.frame], int(t.magnet),
            0, 0, x, y, z,
        )  # fmt: skip
        out.append((start_s + t.time_s, bytes(move.pack(gcs))))
    return out
