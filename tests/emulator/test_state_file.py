"""``--state FILE``: a restarted emulator is the same board (flash, magnet, servo horns)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mcu_emulator import state_file
from mcu_emulator.__main__ import build, main, parser
from mcu_emulator.board import BoardModel
from mcu_emulator.state_file import BoardState
from payload_ctrl.board.framing import encode
from payload_ctrl.board.protocol import MagnetCommand, MagnetOp, MagnetReport


def grabbed_board() -> BoardModel:
    model = BoardModel()
    model.step(0.0)
    model.receive(encode(MagnetCommand(1, MagnetOp.GRAB)), 0.1)
    for t in (0.2, 0.5, 1.0, 2.0, 3.0):
        model.step(t)
    return model


def test_a_board_restarted_from_its_state_is_the_same_board(tmp_path: Path):
    before = grabbed_board()
    assert before.epm.state is MagnetReport.ON and before.firmware.magnet is MagnetReport.ON
    path = tmp_path / "state.json"
    state_file.save(path, BoardState.of(before))

    board = build(parser().parse_args(["--state", str(path)]))
    try:
        after = board.model
        assert after.epm.state is MagnetReport.ON
        assert after.flash.boot_count == before.flash.boot_count
        assert [s.position for s in after.servos] == [round(s.position) for s in before.servos]
        after.step(0.0)
        assert after.firmware.magnet is MagnetReport.ON  # reported from the flash record
        assert after.flash.boot_count == before.flash.boot_count + 1
    finally:
        board.stop()


def test_a_change_under_way_is_finished_in_the_restarted_magnet(tmp_path: Path):
    state = BoardState(3, MagnetReport.ON, True, MagnetReport.MAGNETISING, (512.0, 600.0, 400.0))
    path = tmp_path / "state.json"
    state_file.save(path, state)
    loaded = state_file.load(path)
    assert loaded == state
    args = loaded.model_arguments()
    assert args["epm"].state is MagnetReport.ON
    assert args["start_ticks"] == (512, 600, 400)


def test_no_state_file_yet_starts_a_fresh_board(tmp_path: Path):
    assert state_file.load(tmp_path / "none.json") is None


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"magnet": "UNKNOWN"}, "always in a known state"),
        ({"servo_ticks": [1, 2]}, "need three ticks"),
        ({"servo_ticks": [1, 2, 2000]}, "need three ticks"),
        ({"magnet_record": "HALF"}, "not a board state file"),
        ({"boot_count": None}, "not a board state file"),
    ],
)
def test_a_bad_state_file_is_refused_with_the_reason(tmp_path: Path, capsys, change, message):
    good = json.loads(
        BoardState(1, MagnetReport.OFF, False, MagnetReport.OFF, (512.0, 512.0, 512.0)).to_json()
    )
    path = tmp_path / "state.json"
    path.write_text(json.dumps({**good, **change}), encoding="utf-8")
    with pytest.raises(ValueError, match=message):
        state_file.load(path)
    assert main(["--state", str(path)]) == 2
    assert message in capsys.readouterr().err
