"""The board link: the BaCa wire protocol (docs/board-protocol.md), the conversion to the core's
events, and the serial link.

``protocol`` (ids, commands), ``reports``, ``framing`` (the BaCa codec) and ``convert`` are
sans-I/O; ``link`` owns the serial port (import it explicitly: it imports pyserial).
"""

from payload_ctrl.board.convert import (
    board_limits,
    command_frame,
    magnet_op,
    refusal_event,
    report_event,
    speed_units,
    status_event,
    wire_seq,
)
from payload_ctrl.board.framing import (
    BacaDecoder,
    DecoderCounters,
    DropReason,
    Message,
    Rejected,
    encode,
)
from payload_ctrl.board.protocol import (
    COMMAND_IDS,
    NO_POSITION,
    REPORT_IDS,
    ArmCommand,
    Command,
    InfoRequest,
    LimitCommand,
    MagnetCommand,
    MagnetOp,
    MagnetReport,
    MsgId,
    ParkCommand,
    Ping,
    RefusalReason,
    StatusBits,
)
from payload_ctrl.board.reports import (
    InfoReport,
    RefusalReport,
    Report,
    ServoInfo,
    ServoReport,
    StatusReport,
)

__all__ = [
    "COMMAND_IDS",
    "NO_POSITION",
    "REPORT_IDS",
    "ArmCommand",
    "BacaDecoder",
    "Command",
    "DecoderCounters",
    "DropReason",
    "InfoReport",
    "InfoRequest",
    "LimitCommand",
    "MagnetCommand",
    "MagnetOp",
    "MagnetReport",
    "Message",
    "MsgId",
    "ParkCommand",
    "Ping",
    "RefusalReason",
    "RefusalReport",
    "Rejected",
    "Report",
    "ServoInfo",
    "ServoReport",
    "StatusBits",
    "StatusReport",
    "board_limits",
    "command_frame",
    "encode",
    "magnet_op",
    "refusal_event",
    "report_event",
    "speed_units",
    "status_event",
    "wire_seq",
]
