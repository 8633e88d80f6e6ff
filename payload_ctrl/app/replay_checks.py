"""What a replay checks and says of the recording itself: a .board of another flight, a log
that holds nothing of ours, other claimants to the arm's ids, the decoders' drop counts."""

from __future__ import annotations

import math
from datetime import UTC, datetime
from pathlib import Path

from payload_ctrl.app.players import BoardPlayer, EmulatedBoardPort, MavlinkPlayer, TlogScan
from payload_ctrl.app.process import PayloadProcess
from payload_ctrl.app.recording import LogError
from payload_ctrl.board.framing import DecoderCounters

SAME_FLIGHT_S = 60.0
"""A .board whose records lie further than this (s) outside the .tlog's time span is another
flight's (the board may come up late, or be unplugged a while, in the same flight)."""


def utc(unix_s: float) -> str:
    """``2026-12-15 20:24:07 UTC``."""
    return datetime.fromtimestamp(unix_s, UTC).strftime("%Y-%m-%d %H:%M:%S UTC")


def claim_notes(scan: TlogScan) -> list[str]:
    """What the log's other claimants to the arm's ids sent (each is an input, not the arm),
    and ids that sent as the arm at the same time."""
    arm = ", ".join(f"{s}/{c}" for s, c in sorted(scan.own)) or "not in the log"
    notes = [
        f"{sysid}/{compid} claimed to be the arm ({n} PAYLOAD_ARM_STATUS or arm HEARTBEAT "
        f"packets) and is not: the arm is {arm} (its CRC-valid HEARTBEATs with compid "
        f"{scan.compid}); what {sysid}/{compid} sent was an input"
        for (sysid, compid), n in sorted(scan.claims.items())
    ]
    if scan.rivals:
        both = " and ".join(f"{s}/{c}" for s, c in sorted(scan.rivals))
        notes.append(
            f"{both} sent the arm's HEARTBEAT at the same time: one of them is not the arm, and "
            "the log cannot say which (the packets of both are taken as the arm's)"
        )
    return notes


def vars_of(counters: DecoderCounters) -> dict[str, int]:
    """A decoder's counts by name."""
    return {
        "garbage_bytes": counters.garbage_bytes,
        "bad_checksum": counters.bad_checksum,
        "unknown_id": counters.unknown_id,
        "bad_length": counters.bad_length,
        "bad_value": counters.bad_value,
    }


def check_same_flight(board_log: Path, board: BoardPlayer, scan: TlogScan) -> None:
    """A .board whose first record lies outside the .tlog's time span (its earliest to its
    latest record: a wall clock stepped back makes the last one earlier) is another flight's."""
    if board.first_us is None or math.isnan(scan.first_s):
        return
    first = board.first_us / 1e6
    if not scan.min_s - SAME_FLIGHT_S <= first <= scan.max_s + SAME_FLIGHT_S:
        raise LogError(
            board_log,
            f"foreign: its first record ({utc(first)}) is not within the .tlog's "
            f"({utc(scan.min_s)} to {utc(scan.max_s)}): not the same flight",
        )


def check_content(
    tlog: Path,
    board_log: Path,
    mav: MavlinkPlayer,
    board: BoardPlayer | EmulatedBoardPort,
    process: PayloadProcess,
) -> None:
    """A log whose records parse but hold nothing of ours is foreign: say so."""
    if mav.inputs and not process.codec.counters.packets and not mav.own_packets:
        raise LogError(tlog, f"foreign: none of its {mav.inputs} packets is a valid MAVLink packet")
    if (
        isinstance(board, BoardPlayer)
        and board.bytes_from_board
        and not board.from_board.counters.frames
    ):
        raise LogError(
            board_log,
            f"foreign: no board frame in the {board.bytes_from_board} bytes from the board "
            f"({board.from_board.counters.garbage_bytes} garbage bytes, "
            f"{board.from_board.counters.bad_checksum} bad checksums)",
        )
