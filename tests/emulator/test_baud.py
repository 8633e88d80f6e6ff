"""The board UART at 1 Mbit/s as an option (115200 stays the default): the emulator, the
controller's link and the firmware build agree on it, and a link at another baud hears nothing."""

from __future__ import annotations

from pathlib import Path

import pytest

from mcu_emulator.board import BoardModel
from mcu_emulator.firmware import FirmwareConfig
from mcu_emulator.runner import EmulatedBoard
from payload_ctrl.board.protocol import ArmCommand
from payload_ctrl.board.reports import StatusReport
from payload_ctrl.config import load_config_text
from tests.emulator.test_over_pty import Driver
from tests.settings import board_link

PARK = FirmwareConfig.for_arm().park_ticks
FAST = 1_000_000

pytestmark = pytest.mark.slow


def board(tmp_path: Path, baud: int) -> EmulatedBoard:
    model = BoardModel(start_ticks=PARK, baud_bps=float(baud))
    return EmulatedBoard(link=str(tmp_path / "arm"), baud=float(baud), model=model)


def test_the_configuration_takes_1_mbit_s_and_defaults_to_115200():
    assert load_config_text("").board.baud == 115200
    assert load_config_text("[board]\nbaud = 1000000\n").board.baud == FAST


def test_a_companion_at_1_mbit_s_drives_a_board_at_1_mbit_s(tmp_path: Path):
    with board(tmp_path, FAST) as b:
        d = Driver(board_link(b.path, baud=FAST))
        d.until(lambda s: True)
        d.send(ArmCommand(1, (600, 700, 300), (0, 0, 0)))
        d.until(lambda s: s.last_seq == 1)
        assert b.counters.baud_mismatch_bytes == 0
        d.link.close()


def test_a_companion_at_another_baud_hears_nothing(tmp_path: Path):
    with board(tmp_path, FAST) as b:
        d = Driver(board_link(b.path, baud=115200))
        d.run(0.5)
        assert not [r for _, r in d.reports if isinstance(r, StatusReport)]
        assert b.counters.baud_mismatch_bytes > 0
        d.link.close()
