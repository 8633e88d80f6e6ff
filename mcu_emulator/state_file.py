"""What outlives the emulator process: the board's flash and the physical world, in a JSON file.

A real board that is reset or power-cycled keeps its flash (boot counter, magnet record), the
electro-permanent magnet keeps its magnetisation and the servo horns stay where they are. An
emulator process that is killed and started again is that board only if these are kept; with
``--state FILE`` the emulator loads them at start and writes them while it runs. The file is
written to a temporary name and renamed over the old one, so a kill leaves the previous complete
state, at most one save period old.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcu_emulator.board import BoardModel
from mcu_emulator.epm import Epm
from mcu_emulator.flash import Flash
from payload_ctrl.board.protocol import MagnetReport


@dataclass(frozen=True, slots=True)
class BoardState:
    """The board's flash, the magnet's own state and the servo horns (ticks)."""

    boot_count: int
    magnet_record: MagnetReport
    magnet_changing: bool
    magnet: MagnetReport
    servo_ticks: tuple[float, float, float]

    @classmethod
    def of(cls, model: BoardModel) -> BoardState:
        """The state of ``model`` now."""
        s = model.servos
        return cls(
            model.flash.boot_count,
            model.flash.magnet,
            model.flash.magnet_changing,
            model.epm.state,
            (s[0].position, s[1].position, s[2].position),
        )

    def to_json(self) -> str:
        return json.dumps(
            {
                "boot_count": self.boot_count,
                "magnet_record": self.magnet_record.name,
                "magnet_changing": self.magnet_changing,
                "magnet": self.magnet.name,
                "servo_ticks": list(self.servo_ticks),
            }
        )

    @classmethod
    def from_json(cls, text: str) -> BoardState:
        """Parse a state file; ValueError (with the key) when it is not one."""
        try:
            d = json.loads(text)
            ticks = tuple(float(t) for t in d["servo_ticks"])
            if len(ticks) != 3 or not all(math.isfinite(t) and 0.0 <= t <= 1023.0 for t in ticks):
                raise ValueError(f"servo_ticks = {d['servo_ticks']!r}: need three ticks in 0..1023")
            state = cls(
                int(d["boot_count"]) & 0xFFFF,
                MagnetReport[d["magnet_record"]],
                bool(d["magnet_changing"]),
                MagnetReport[d["magnet"]],
                (ticks[0], ticks[1], ticks[2]),
            )
        except (KeyError, TypeError, AttributeError, json.JSONDecodeError) as exc:
            raise ValueError(f"not a board state file: {exc!r}") from exc
        if state.magnet is MagnetReport.UNKNOWN:
            raise ValueError("magnet = UNKNOWN: the magnet itself is always in a known state")
        return state

    def model_arguments(self) -> dict[str, Any]:
        """``BoardModel`` keyword arguments that start a board in this state."""
        t = self.servo_ticks
        return {
            "start_ticks": (round(t[0]), round(t[1]), round(t[2])),
            "flash": Flash.with_record(self.boot_count, self.magnet_record, self.magnet_changing),
            # a change under way when the board went away has finished by now
            "epm": Epm(state=_settled(self.magnet)),
        }


def _settled(magnet: MagnetReport) -> MagnetReport:
    if magnet is MagnetReport.MAGNETISING:
        return MagnetReport.ON
    if magnet is MagnetReport.DEMAGNETISING:
        return MagnetReport.OFF
    return magnet


def load(path: Path) -> BoardState | None:
    """The state kept in ``path``, or None when there is no such file yet."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    return BoardState.from_json(text)


def save(path: Path, state: BoardState) -> None:
    """Replace ``path`` with ``state`` (write a temporary file, then rename)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(state.to_json(), encoding="utf-8")
    os.replace(tmp, path)
