"""A companion on the emulated board's wire, in simulated time (no pty, no clock)."""

from __future__ import annotations

from mcu_emulator.board import BoardModel
from payload_ctrl.board.framing import BacaDecoder, encode
from payload_ctrl.board.protocol import REPORT_IDS, Command
from payload_ctrl.board.reports import InfoReport, RefusalReport, Report, StatusReport


class SimCompanion:
    """Steps ``board`` every ``dt`` seconds and decodes what it sends."""

    def __init__(self, board: BoardModel, dt: float = 0.002) -> None:
        self.board = board
        self.dt = dt
        self.now = 0.0
        self.decoder = BacaDecoder(REPORT_IDS)
        self.reports: list[tuple[float, Report]] = []

    def send(self, command: Command) -> None:
        self.board.receive(encode(command), self.now)

    def run(self, seconds: float) -> list[tuple[float, Report]]:
        """Run for ``seconds``; returns the reports that arrived, with their times."""
        end = self.now + seconds
        new: list[tuple[float, Report]] = []
        while self.now < end - 1e-12:
            self.now += self.dt
            for item in self.decoder.feed(self.board.step(self.now)):
                if isinstance(item, (StatusReport, RefusalReport, InfoReport)):
                    new.append((self.now, item))
        self.reports += new
        return new

    def statuses(self, seconds: float) -> list[tuple[float, StatusReport]]:
        return [(t, r) for t, r in self.run(seconds) if isinstance(r, StatusReport)]

    def last_status(self) -> StatusReport:
        for _, r in reversed(self.reports):
            if isinstance(r, StatusReport):
                return r
        raise AssertionError("no status yet")

    def last_info(self) -> InfoReport:
        for _, r in reversed(self.reports):
            if isinstance(r, InfoReport):
                return r
        raise AssertionError("no info yet")

    def refusals(self) -> list[RefusalReport]:
        return [r for _, r in self.reports if isinstance(r, RefusalReport)]
