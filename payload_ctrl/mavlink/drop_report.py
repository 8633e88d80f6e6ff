"""Every MAVLink-side drop counter in one place, for the process's log line.

The codec counts what it could not take (garbage, bad CRC or length, unknown ids, signing
refusals) and vehicle data from anyone but our autopilot; the component counts what was not for
it (other targets, broadcasts left to the autopilot, echoes of our own packets); the UDP server
counts what its peer table did; the replay guard counts reservations it could not save.
"""

from __future__ import annotations

from dataclasses import dataclass

from payload_ctrl.mavlink.adapter import LinkCounters
from payload_ctrl.mavlink.component_config import ComponentCounters
from payload_ctrl.mavlink.signing import ReplayGuard
from payload_ctrl.mavlink.udp_server import PeerCounters, PeerTable


@dataclass(frozen=True, slots=True)
class MavlinkDrops:
    """The MAVLink side's counters, as they stand (the objects that count, not copies)."""

    link: LinkCounters
    """The codec's."""
    component: ComponentCounters
    """The component's."""
    peers: PeerTable | None
    """The UDP server's peer table (None: not a ``udpin`` link)."""
    signing: ReplayGuard
    """The codec's replay guard (``save_errors``)."""

    def refusals(self) -> tuple[int, ...]:
        """The counts that are a refusal or a loss: when one grows it is a warning."""
        p = self._peer_counters()
        return (self.link.dropped, self.signing.save_errors, p.send_errors, p.kept_full)

    def others(self) -> tuple[int, ...]:
        """The counts of what was left alone as not ours, and of peers coming and going."""
        c, p = self.component, self._peer_counters()
        return (
            c.not_for_us,
            c.broadcasts_left,
            c.echoes,
            self.link.foreign_vehicle_data,
            p.new_peers,
            p.known_peers,
            p.evicted,
            p.demoted,
            p.expired,
            p.kept,
        )

    def _peer_counters(self) -> PeerCounters:
        """The peer table's counters (all zero without a ``udpin`` link)."""
        return self.peers.counters if self.peers else PeerCounters()

    def line(self) -> str:
        """One log line with every counter (``ignored``, valid packets of no use, included)."""
        link, c = self.link, self.component
        text = (
            f"MAVLink packets dropped: {link.dropped} ({link.garbage} garbage, "
            f"{link.bad_packet} bad packet, {link.unknown_id} unknown id, "
            f"{link.bad_signature} bad signature, {link.replayed} replayed, "
            f"{link.unsigned_refused} unsigned refused); not for us: {c.not_for_us} other "
            f"target, {c.broadcasts_left} broadcast left to the autopilot, {c.echoes} echo of "
            f"our own, {link.foreign_vehicle_data} vehicle data from others; "
            f"{link.ignored} valid packets of no use"
        )
        if self.peers is not None:
            p = self.peers.counters
            text += (
                f"; UDP peers: {len(self.peers)} in the table, {p.new_peers} new, "
                f"{p.known_peers} known, {p.evicted} pushed out, {p.demoted} demoted, "
                f"{p.expired} expired, {p.send_errors} send errors, {p.kept} kept for answers "
                f"owed ({p.kept_full} not: full)"
            )
        if self.signing.save_errors:
            text += (
                f"; {self.signing.save_errors} signing reservations not saved "
                f"({self.signing.last_error})"
            )
        return text
