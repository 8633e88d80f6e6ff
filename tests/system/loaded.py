"""A capture recorded while two busy loops share the cores, and its replay (the system test and
``bench/bench_replay_load.py``)."""

from __future__ import annotations

import contextlib
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

from payload_ctrl.app.divergence import Decision
from payload_ctrl.app.replay import ReplayOptions, replay
from payload_ctrl.app.replay_result import ReplayListener, ReplayResult
from payload_ctrl.config import load_config
from sitl_scripts.ground_station import capture
from tests.system.conftest import start_ready

BUSY_LOOPS = 2
"""Processes that only spin (``while True: pass``): one a core of the test machine."""


@contextlib.contextmanager
def busy_loops(n: int = BUSY_LOOPS) -> Iterator[list[subprocess.Popen[bytes]]]:
    """``n`` processes spinning on the CPU while the block runs; killed (by their pid) after."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield procs
    finally:
        for proc in procs:
            proc.kill()
            proc.wait()


def record_loaded_capture(folder: Path) -> Path:
    """Start the system and run the demo's capture cycle while two busy loops run, stop the
    controller (its recording complete); returns the recording's stem."""
    with busy_loops():
        system = start_ready(folder)
        try:
            assert system.gcs is not None
            assert capture(system.gcs, (0.10, 0.0, 0.28)), system.diagnostics()
        finally:
            system.close()
    return system.stem


class BoardCommands(ReplayListener):
    """The board commands of both sides, in order."""

    def __init__(self) -> None:
        self.seen: dict[str, list[Decision]] = {"recorded": [], "reproduced": []}

    def board_command(self, side: str, decision: Decision) -> None:
        self.seen[side].append(decision)

    def not_bit_equal(self) -> int:
        """Commands of the two sides, in order, that are not the very same (goals, speeds and
        magnet to the tick), and commands one side has more of."""
        rec, rep = self.seen["recorded"], self.seen["reproduced"]
        pairs = zip(rec, rep, strict=False)
        return abs(len(rec) - len(rep)) + sum(a.key != b.key for a, b in pairs)


def replay_recorded(stem: Path) -> tuple[ReplayResult, int]:
    """Replay ``stem`` with the configuration its controller ran with; the result, and how
    many board commands were not reproduced bit for bit (``BoardCommands.not_bit_equal``)."""
    heard = BoardCommands()
    config = load_config(stem.parent / "payload-ctrl.toml")
    result = replay(stem, config, ReplayOptions(listeners=[heard]))
    return result, heard.not_bit_equal()
