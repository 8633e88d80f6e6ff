"""The process writes a move's board frame before it answers the command (latency first), and
the recording keeps the command before its answer, both at the time of the pass that took it."""

from __future__ import annotations

from pathlib import Path

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.recording import TO_BOARD, read_board_log, read_tlog
from payload_ctrl.board.framing import BacaDecoder
from payload_ctrl.board.protocol import COMMAND_IDS, ArmCommand, Ping
from tests.app.parked import parked_process


def test_the_board_frame_goes_out_before_the_in_progress_ack(tmp_path: Path):
    with parked_process(tmp_path) as parked:
        process = parked.process
        order: list[str] = []
        board_out, send = process.board.on_bytes_out, process.transport.send
        assert board_out is not None

        def frame_out(data: bytes) -> None:
            order.append("frame")
            board_out(data)

        def packet_out(packet: bytes) -> None:
            order.append(f"packet {packet[7] | packet[8] << 8}")
            send(packet)

        process.board.on_bytes_out = frame_out
        process.transport.send = packet_out  # type: ignore[method-assign]
        parked.send_move(0.05, 0.0, 0.25)
        assert parked.step_until(lambda: bool(parked.arm_commands()))
    ack = f"packet {dialect.MAVLINK_MSG_ID_COMMAND_ACK}"
    assert ack in order and order.index("frame") < order.index(ack), order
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
    assert len(sent) == 1
    # one pass took the command, sent the frame and answered: all three at its time
    assert records[0][0] == sent[0] == records[1][0]
