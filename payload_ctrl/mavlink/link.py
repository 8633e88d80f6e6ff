"""The MAVLink I/O edge for the process's loop: a transport, a codec and the signing timestamp.

Bytes never leave this object: the loop gets decoded events from :meth:`MavlinkLink.receive`,
hands them to :class:`~payload_ctrl.mavlink.component.MavlinkComponent`, and gives the component's
MAVLink outputs back to :meth:`MavlinkLink.send` (and ``SysidChanged`` to :meth:`apply`).
"""

from __future__ import annotations

import time
from pathlib import Path

from payload_ctrl.mavlink.adapter import DecodedEvent, MavlinkCodec, MavlinkTransport
from payload_ctrl.mavlink.messages import MavlinkOut, SysidChanged
from payload_ctrl.mavlink.signing import signing_from_key_file, store_timestamp

PERSIST_PERIOD_S = 10.0
"""How often the signing timestamp is written to its file while running."""


class MavlinkLink:
    """One MAVLink connection with our identity.

    Parameters
    ----------
    url
        Connection string (``udpin:``, ``udpout:``, ``tcp:``, ``tcpin:``, ``DEVICE,BAUD``).
    sysid, compid
        Our ids (the sysid may change later through :meth:`apply`).
    key_path
        Signing key file, or None for an unsigned link; the timestamp is kept next to it.
    signing_required
        With a key: refuse unsigned packets.
    """

    def __init__(
        self,
        url: str,
        sysid: int,
        compid: int,
        *,
        key_path: Path | None = None,
        signing_required: bool = True,
    ) -> None:
        signing = None
        if key_path is not None:
            signing = signing_from_key_file(
                key_path, required=signing_required, unix_time_s=time.time()
            )
        self.codec = MavlinkCodec(sysid, compid, signing)
        self.transport = MavlinkTransport(url)
        self._key_path = key_path
        self._next_persist_s = -float("inf")

    def fileno(self) -> int | None:
        """Descriptor to wait on for incoming bytes."""
        return self.transport.fileno()

    def receive(self) -> list[DecodedEvent]:
        """Decode everything waiting (one datagram at a time for UDP)."""
        events: list[DecodedEvent] = []
        boundary = self.transport.is_datagram
        while data := self.transport.recv():
            events.extend(self.codec.decode(data, packet_boundary=boundary))
        return events

    def send(self, out: MavlinkOut) -> None:
        """Encode and send one output."""
        self.transport.send(self.codec.encode(out))

    def apply(self, change: SysidChanged) -> None:
        """Take the component's new system id into the header of what we send."""
        self.codec.sysid = change.sysid

    def persist_signing(self, now: float, *, force: bool = False) -> None:
        """Write the signing timestamp when ``PERSIST_PERIOD_S`` has passed (or ``force``)."""
        if self._key_path is None or not (force or now >= self._next_persist_s):
            return
        store_timestamp(self._key_path, self.codec.signing_timestamp)
        self._next_persist_s = now + PERSIST_PERIOD_S

    def close(self) -> None:
        """Persist the signing timestamp and close the transport."""
        self.persist_signing(0.0, force=True)
        self.transport.close()
