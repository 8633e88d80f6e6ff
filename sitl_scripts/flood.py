"""A flood of one-shot UDP senders: each datagram from a new socket (a new source port).

Half the datagrams are garbage, half a valid HEARTBEAT of a ground station (MAV_TYPE_GCS, so no
one mistakes it for an autopilot) from a random sysid 2-250: the senders a UDP server must not
keep for good. Seeded, paced at ``--rate`` datagrams a second.

Run: ``python -m sitl_scripts.flood --port 14560 --senders 20000 --rate 10000``; it prints
``SENT <n> <seconds>`` when done.
"""

from __future__ import annotations

import argparse
import random
import socket
import time

from mavlink_defs.generated import payload_ctrl as dialect

MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8


def datagrams(seed: int) -> list[bytes]:
    """The datagrams the flood cycles through: garbage and valid HEARTBEATs."""
    rng = random.Random(seed)
    out = []
    for _ in range(64):
        mav = dialect.MAVLink(None, srcSystem=rng.randint(2, 250), srcComponent=190)
        out.append(
            bytes(mav.heartbeat_encode(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, 4).pack(mav))
        )
        out.append(bytes(rng.randrange(256) for _ in range(rng.randint(1, 40))))
    return out


def flood(host: str, port: int, senders: int, rate_hz: float, seed: int = 1) -> float:
    """Send ``senders`` datagrams, each from a new socket, ``rate_hz`` a second; the time taken."""
    payloads = datagrams(seed)
    start = time.monotonic()
    for i in range(senders):
        due = start + i / rate_hz
        delay = due - time.monotonic()
        if delay > 0.001:
            time.sleep(delay)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(payloads[i % len(payloads)], (host, port))
    return time.monotonic() - start


def main() -> None:
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--senders", type=int, default=20_000)
    parser.add_argument("--rate", type=float, default=10_000.0, help="datagrams a second")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    took = flood(args.host, args.port, args.senders, args.rate, args.seed)
    print(f"SENT {args.senders} {took:.3f}", flush=True)


if __name__ == "__main__":
    main()
