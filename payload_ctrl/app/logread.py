"""Reading a recorded .tlog back as plain records (for plots, replay checks and tests).

The packets are decoded with the project's dialect (common + payload_ctrl), so the arm's own
PAYLOAD_ARM_STATUS is read too; what leaves here is the message name and its fields as a dict.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.recording import read_tlog


class LogRecord(NamedTuple):
    """One recorded message: Unix time (s), sender ids, name and fields."""

    time_s: float
    sysid: int
    compid: int
    name: str
    fields: dict[str, Any]


def read_messages(path: Path) -> Iterator[LogRecord]:
    """Every decodable message of a .tlog (undecodable packets are skipped)."""
    mav = dialect.MAVLink(None)
    mav.robust_parsing = True
    for time_us, packet in read_tlog(path):
        for msg in mav.parse_buffer(packet) or []:
            name = msg.get_type()
            if name == "BAD_DATA":
                continue
            yield LogRecord(
                time_us / 1e6,
                msg.get_srcSystem(),
                msg.get_srcComponent(),
                name,
                msg.to_dict(),
            )
