"""Every MAVLink packet the process drops or leaves alone is counted where a user sees it: in
the log line (when the counts grow) and in the standard mirror (PC_DROPS, PC_NOT4US)."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from mavlink_defs.generated import payload_ctrl as dialect
from tests.app.parked import parked_process

MOVE = 47100


def test_wrong_target_echo_broadcast_and_bad_crc_are_logged_and_mirrored(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
):
    with parked_process(tmp_path) as parked, caplog.at_level(logging.INFO, "payload_ctrl"):
        gcs = parked.mav
        echo = dialect.MAVLink(None, srcSystem=1, srcComponent=50)  # our own ids
        bad_crc = bytearray(
            gcs.command_long_encode(1, 50, MOVE, 0, 12, 0, 0, 0, 0.05, 0, 0.25).pack(gcs)
        )
        bad_crc[-1] ^= 0xFF
        datagram = b"".join(
            [
                gcs.command_long_encode(2, 50, MOVE, 0, 12, 0, 0, 0, 0.05, 0, 0.25).pack(gcs),
                echo.command_long_encode(1, 50, MOVE, 0, 12, 0, 0, 0, 0.05, 0, 0.25).pack(echo),
                gcs.command_long_encode(1, 0, 31999, 0, 0, 0, 0, 0, 0, 0, 0).pack(gcs),
                bytes(bad_crc),
            ]
        )
        parked.sock.sendto(datagram, ("127.0.0.1", parked.port))

        def logged() -> str:
            lines = [
                r.getMessage()
                for r in caplog.records
                if "MAVLink packets dropped" in r.getMessage()
            ]
            return lines[-1] if lines else ""

        assert parked.step_until(lambda: bool(logged()))
        line = logged()
        for part in (
            "dropped: 1 (",
            "1 bad packet",
            "1 other target",
            "1 broadcast left to the autopilot",
            "1 echo of our own",
            "UDP peers: 1 in the table, 0 new, 1 known",
        ):
            assert part in line, line
        assert [
            r.levelno for r in caplog.records if "MAVLink packets dropped" in r.getMessage()
        ] == [logging.WARNING]

        mirror: dict[str, int] = {}

        def mirrored() -> bool:
            for m in parked.received():
                if m.get_type() == "NAMED_VALUE_INT":
                    mirror[m.name] = m.value
            return "PC_DROPS" in mirror and "PC_NOT4US" in mirror

        assert parked.step_until(mirrored)
        assert (mirror["PC_DROPS"], mirror["PC_NOT4US"]) == (1, 3)
        assert parked.arm_commands() == []  # none of them moved the arm
