"""The process writes a move's board frame before it answers the command (latency first), and
the recording keeps the command before its answer."""

from __future__ import annotations

import itertools
from pathlib import Path

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.recording import TO_BOARD, read_board_log, read_tlog
from payload_ctrl.board.protocol import COMMAND_IDS, ArmCommand, BacaDecoder, Ping
from tests.app.parked import parked_process


def test_the_board_frame_goes_out_before_the_in_progress_ack(tmp_path: Path):
    ticks = itertools.count()
    # every record 1 ms after the last
    with parked_process(tmp_path, wall=lambda: 1_700_000_000.0 + next(ticks) * 1e-3) as parked:
        parked.send_move(0.05, 0.0, 0.25)
        assert parked.step_until(lambda: bool(parked.arm_commands()))
    written = [r for r in read_board_log(tmp_path / "rec.board") if r.direction == TO_BOARD]
    assert BacaDecoder(COMMAND_IDS).feed(written[0].data) == [Ping()]  # sent when the port opened
    sent = [
        r.time_us
        for r in written
        if any(isinstance(f, ArmCommand) for f in BacaDecoder(COMMAND_IDS).feed(r.data))
    ]
    parse = dialect.MAVLink(None)
    records = [
        (t, m.get_type())
        for t, packet in read_tlog(tmp_path / "rec.tlog")
        for m in parse.parse_buffer(packet) or []
        if m.get_type() in ("COMMAND_LONG", "COMMAND_ACK") and m.command == 47100
    ]
    kinds = [kind for _, kind in records]
    assert kinds[:2] == ["COMMAND_LONG", "COMMAND_ACK"], kinds  # file order: cause, then answer
    times = [t for t, _ in records]
    assert times == sorted(times)
    assert len(sent) == 1
    # stamped on arrival, then the frame, then the answer
    assert times[0] < sent[0] < times[1]
