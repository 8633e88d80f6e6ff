"""pymavlink's parser of the dialect, with a signature check that tells a forgery from a replay.

The signed streams' timestamps (10 us units) are kept by a :class:`ReplayGuard`, which keeps them
across restarts; RADIO_STATUS is let in unsigned (radios cannot sign).
"""

from __future__ import annotations

import hashlib
import struct
from typing import Any

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.mavlink.signing import ReplayGuard

_SIGNATURE_LEN = 6
_NEW_STREAM_MAX_LAG = 6_000_000
"""A new signed stream may start at most 60 s (in 10 us units) behind our timestamp."""
_RADIO_STATUS = 109
"""RADIO_STATUS comes from radios that cannot sign: accepted unsigned (MAVLink signing guide)."""


class CheckedMAVLink(dialect.MAVLink):  # type: ignore[misc]
    """pymavlink's parser with a signature check that tells a forgery from a replay.

    pymavlink's own check records a stream's timestamp before it verifies the signature, so one
    forged packet with a far-future timestamp would lock the real sender out; here the signature is
    checked first and only a verified packet moves the stream's timestamp. The streams' timestamps
    are kept by a :class:`ReplayGuard`, which keeps them across restarts.
    """

    def __init__(self, src_system: int, src_component: int) -> None:
        super().__init__(None, srcSystem=src_system, srcComponent=src_component)
        self.robust_parsing = True
        self.signature_faults: list[str] = []
        """Why each refused packet not yet reported was refused, in order: "signature",
        "replay" or "unsigned" (one per "Invalid signature" bad-data message)."""
        self._fault = ""
        self.signing_required = False
        self._check_failed = False
        self.replay_guard = ReplayGuard()

    def check_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        self._check_failed = True
        self._fault = "signature"
        key = self.signing.secret_key
        digest = hashlib.sha256(key + bytes(msgbuf[:-_SIGNATURE_LEN])).digest()
        if digest[:_SIGNATURE_LEN] != bytes(msgbuf[-_SIGNATURE_LEN:]):
            return False
        low, high = struct.unpack_from("<IH", msgbuf, len(msgbuf) - 12)
        timestamp = low | (high << 32)
        stream = (msgbuf[-13], src_system, src_component)
        guard = self.replay_guard
        if not guard.admits(stream, timestamp) or (
            guard.is_new(stream) and timestamp + _NEW_STREAM_MAX_LAG < self.signing.timestamp
        ):
            self._fault = "replay"
            return False
        guard.accept(stream, timestamp)
        self.signing.timestamp = max(self.signing.timestamp, timestamp)
        self._check_failed = False
        return True

    def allow_unsigned(self, _mav: Any, msg_id: int) -> bool:
        """pymavlink's ``allow_unsigned_callback``: never a failed signature, else per policy."""
        if self._check_failed:  # asked about a packet whose signature just failed
            self._check_failed = False
            self.signature_faults.append(self._fault)
            return False
        if self.signing_required and msg_id != _RADIO_STATUS:
            self.signature_faults.append("unsigned")
            return False
        return True
