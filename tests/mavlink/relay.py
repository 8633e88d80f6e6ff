"""A relay that, like ArduPilot, forwards only packets whose CRC_EXTRA it knows (tests only).

    python -m tests.mavlink.relay --to PORT

Listens on 127.0.0.1 (an OS-chosen port, printed as ``READY <port>``) for the ground station and
forwards to the component at 127.0.0.1:PORT, and back. Each direction parses with pymavlink's
*common* dialect: a packet of a message common.xml does not define (the payload-ctrl dialect's
own messages) cannot have its CRC checked and is dropped, as an autopilot does; COMMAND_LONG /
COMMAND_INT carrying the dialect's command numbers pass, being common messages. On exit (stdin
closed) it prints ``DROPPED <n>``.
"""

from __future__ import annotations

import argparse
import select
import socket
import sys

from pymavlink.dialects.v20 import common


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--to", type=int, required=True)
    args = parser.parse_args()
    gcs_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs_side.bind(("127.0.0.1", 0))
    comp_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    comp_side.bind(("127.0.0.1", 0))
    component = ("127.0.0.1", args.to)
    parsers = {gcs_side: common.MAVLink(None), comp_side: common.MAVLink(None)}
    for mav in parsers.values():
        mav.robust_parsing = True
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
            if sock is gcs_side:
                gcs_addr = addr
            for msg in parsers[sock].parse_buffer(data) or []:
                if msg.get_msgId() < 0:  # unknown id (CRC not checkable) or bad data
                    dropped += 1
                    continue
                packet = bytes(msg.get_msgbuf())
                if sock is gcs_side:
                    comp_side.sendto(packet, component)
                elif gcs_addr is not None:
                    gcs_side.sendto(packet, gcs_addr)
    print(f"DROPPED {dropped}", flush=True)


if __name__ == "__main__":
    main()
