"""A relay between a ground station and the component: an autopilot's filter, a lossy radio.

    python -m tests.mavlink.relay --to PORT [--dialect payload_ctrl] [--drop P --seed N]

Listens on 127.0.0.1 (an OS-chosen port, printed as ``READY <port>``) for the ground station and
forwards to the component at 127.0.0.1:PORT, and back. Each direction parses with pymavlink's
*common* dialect by default: a packet of a message common.xml does not define (the payload-ctrl
dialect's own messages) cannot have its CRC checked and is dropped, as an autopilot does;
COMMAND_LONG / COMMAND_INT carrying the dialect's command numbers pass, being common messages.
With ``--dialect payload_ctrl`` every valid packet passes (a direct link).

``--drop P`` also loses each packet with probability P, each way, like a poor radio. The draws
are seeded per direction and message id, so a message stream of a fixed length (the COMMAND_ACKs
of a scenario) loses the same packets however the other streams are timed. ``--lose-acks CMD``
loses every final (not IN_PROGRESS) COMMAND_ACK of command CMD on its way to the ground station;
``--late-acks CMD:S`` delivers them S seconds late instead. On exit (stdin closed) it prints
``LATE <json>`` (final ACKs delivered late, by command), ``LOST <json>`` (lost packets by
direction and message name), then ``DROPPED <n>`` (unknown messages).
"""

from __future__ import annotations

import argparse
import json
import random
import select
import socket
import sys
import time
from typing import Any

from pymavlink.dialects.v20 import common

from mavlink_defs.generated import payload_ctrl


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--to", type=int, required=True)
    parser.add_argument("--dialect", choices=("common", "payload_ctrl"), default="common")
    parser.add_argument("--drop", type=float, default=0.0, help="loss probability, each way")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--lose-acks", type=int, action="append", default=[], metavar="CMD")
    parser.add_argument("--late-acks", action="append", default=[], metavar="CMD:S")
    args = parser.parse_args()
    late_s = {int(c): float(s) for c, s in (a.split(":") for a in args.late_acks)}
    dialect: Any = common if args.dialect == "common" else payload_ctrl
    gcs_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs_side.bind(("127.0.0.1", 0))
    comp_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    comp_side.bind(("127.0.0.1", 0))
    component = ("127.0.0.1", args.to)
    parsers = {gcs_side: dialect.MAVLink(None), comp_side: dialect.MAVLink(None)}
    for mav in parsers.values():
        mav.robust_parsing = True
    draws: dict[tuple[str, int], random.Random] = {}
    lost: dict[str, int] = {}
    late: dict[str, int] = {}
    held: list[tuple[float, bytes]] = []
    """Final ACKs to deliver late: (monotonic time due, packet), the earliest first."""
    gcs_addr: tuple[str, int] | None = None
    dropped = 0
    print(f"READY {gcs_side.getsockname()[1]}", flush=True)
    while True:
        wait_s = min(1.0, max(0.0, held[0][0] - time.monotonic())) if held else 1.0
        readable, _, _ = select.select([gcs_side, comp_side, sys.stdin], [], [], wait_s)
        if sys.stdin in readable and not sys.stdin.readline():
            break
        while held and held[0][0] <= time.monotonic() and gcs_addr is not None:
            gcs_side.sendto(held.pop(0)[1], gcs_addr)
        for sock in (gcs_side, comp_side):
            if sock not in readable:
                continue
            data, addr = sock.recvfrom(65536)
            way = "up" if sock is gcs_side else "down"
            if sock is gcs_side:
                gcs_addr = addr
            for msg in parsers[sock].parse_buffer(data) or []:
                if msg.get_msgId() < 0:  # unknown id (CRC not checkable) or bad data
                    dropped += 1
                    continue
                if args.drop > 0.0:
                    key = (way, msg.get_msgId())
                    draw = draws.setdefault(key, random.Random(f"{args.seed}:{way}:{key[1]}"))
                    if draw.random() < args.drop:
                        name = f"{way} {msg.get_type()}"
                        lost[name] = lost.get(name, 0) + 1
                        continue
                packet = bytes(msg.get_msgbuf())
                final_ack = way == "down" and msg.get_type() == "COMMAND_ACK" and msg.result != 5
                if final_ack and msg.command in args.lose_acks:
                    name = f"down COMMAND_ACK {msg.command}"
                    lost[name] = lost.get(name, 0) + 1
                    continue
                if final_ack and msg.command in late_s:
                    late[str(msg.command)] = late.get(str(msg.command), 0) + 1
                    held.append((time.monotonic() + late_s[msg.command], packet))
                    held.sort(key=lambda h: h[0])
                    continue
                if sock is gcs_side:
                    comp_side.sendto(packet, component)
                elif gcs_addr is not None:
                    gcs_side.sendto(packet, gcs_addr)
    print(f"LATE {json.dumps(late, sort_keys=True)}", flush=True)
    print(f"LOST {json.dumps(lost, sort_keys=True)}", flush=True)
    print(f"DROPPED {dropped}", flush=True)


if __name__ == "__main__":
    main()
