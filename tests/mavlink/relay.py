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
of a scenario) loses the same packets however the other streams are timed. On exit (stdin
closed) it prints ``LOST <json>`` (lost packets by direction and message name), then
``DROPPED <n>`` (unknown messages).
"""

from __future__ import annotations

import argparse
import json
import random
import select
import socket
import sys
from typing import Any

from pymavlink.dialects.v20 import common

from mavlink_defs.generated import payload_ctrl


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--to", type=int, required=True)
    parser.add_argument("--dialect", choices=("common", "payload_ctrl"), default="common")
    parser.add_argument("--drop", type=float, default=0.0, help="loss probability, each way")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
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
    gcs_addr: tuple[str, int] | None = None
    dropped = 0
    print(f"READY {gcs_side.getsockname()[1]}", flush=True)
    while True:
        readable, _, _ = select.select([gcs_side, comp_side, sys.stdin], [], [], 1.0)
        if sys.stdin in readable and not sys.stdin.readline():
            break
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
                if sock is gcs_side:
                    comp_side.sendto(packet, component)
                elif gcs_addr is not None:
                    gcs_side.sendto(packet, gcs_addr)
    print(f"LOST {json.dumps(lost, sort_keys=True)}", flush=True)
    print(f"DROPPED {dropped}", flush=True)


if __name__ == "__main__":
    main()
