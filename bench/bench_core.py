"""Controller core cost per ATTITUDE sample and per target, next to bare pymavlink parsing.

The floor is pymavlink's ``parse_buffer`` on a stream of the same ATTITUDE messages, measured in
the same run. Goal: the core's cost per attitude sample at most 1.5x the parse of one message.
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, run by path

from pymavlink.dialects.v20 import common as mavlink2

from payload_ctrl.core.controller import Controller
from payload_ctrl.core.events import (
    BoardCommandOut,
    BoardFlags,
    BoardIdentity,
    BoardStatus,
    MagnetState,
    MoveRequest,
    Requester,
    TargetFrame,
)
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.kinematics import default_arm
from tests.settings import controller_settings

N = 20_000
REPEATS = 7


def median_per_item_us(run: Callable[[], int]) -> float:
    """Median over REPEATS of (wall time / items) in us."""
    samples = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        items = run()
        samples.append((time.perf_counter() - t0) / items * 1e6)
    return statistics.median(samples)


def attitude_bytes() -> bytes:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    out = bytearray()
    for k in range(N):
        t = k * 0.01
        msg = mavlink2.MAVLink_attitude_message(
            int(t * 1000), 0.1 * math.sin(t), 0.05 * math.cos(t), 1.0, 0.1, 0.05, 0.0
        )
        out += msg.pack(mav)
    return bytes(out)


def main() -> None:
    data = attitude_bytes()

    def parse() -> int:
        mav = mavlink2.MAVLink(None)
        mav.robust_parsing = True
        msgs = mav.parse_buffer(data) or []
        return len(msgs)

    samples = [
        AttitudeSample(
            k * 0.01, 0.1 * math.sin(k * 0.01), 0.05 * math.cos(k * 0.01), 1.0, 0.1, 0.05, 0.0
        )
        for k in range(N)
    ]
    park = default_arm().park_rad
    board = BoardStatus(
        park, (False, False, False), MagnetState.OFF, (0, 0, 0), 0, 1, BoardFlags.NONE
    )
    info = BoardIdentity((1, 1, 0), 0, (1, 2, 3), (12, 12, 12))  # the arm's servos: moves run

    def core_attitude() -> int:
        ctl = Controller(controller_settings())
        ctl.step(0.0, board)
        ctl.step(0.0, info)
        for k, sample in enumerate(samples):
            ctl.step(10.0 + k * 0.01, sample)
            if k % 5 == 0:  # the board's 20 Hz status keeps the link alive
                ctl.step(10.0 + k * 0.01, board)
        return len(samples)  # the board statuses are charged to the samples: conservative

    gcs = Requester(255, 190)
    targets = [
        MoveRequest(i, gcs, TargetFrame.BODY_FRD, (0.05 + 0.0001 * (i % 500), 0.02, 0.24))
        for i in range(2000)
    ]

    def core_targets() -> int:
        ctl = Controller(controller_settings())
        ctl.step(0.0, board)
        ctl.step(0.0, info)
        for i, req in enumerate(targets):
            ctl.step(0.001 * i, req)
        return len(targets)

    def core_targets_at_rest() -> int:
        """The same, each arm command answered as the firmware does (a STATUS showing it taken)
        and the arm standing at its goal by the next (a second STATUS): each move starts from
        an arm at rest, no goal left to turn to."""
        ctl = Controller(controller_settings())
        ctl.step(0.0, board)
        ctl.step(0.0, info)
        for i, req in enumerate(targets):
            for out in ctl.step(0.002 * i, req):
                if isinstance(out, BoardCommandOut):
                    there = replace(board, joints_rad=out.joints_rad, last_seq=out.seq)
                    ctl.step(0.002 * i + 0.0005, there)
                    ctl.step(0.002 * i + 0.001, there)
        return len(targets)

    parse_us = median_per_item_us(parse)
    att_us = median_per_item_us(core_attitude)
    tgt_us = median_per_item_us(core_targets)
    print(f"pymavlink parse_buffer, ATTITUDE: {parse_us:6.2f} us a message (floor)")
    print(
        f"core step, per attitude sample:   {att_us:6.2f} us, ratio {att_us / parse_us:4.2f}"
        " (goal <= 1.5)"
    )
    print(
        f"core step, per body-frame move:   {tgt_us:6.2f} us, ratio {tgt_us / parse_us:4.2f}"
        " (none shown taken: 8 goals in play)"
    )
    rest_us = median_per_item_us(core_targets_at_rest)
    print(
        f"  from an arm at rest:             {rest_us:6.2f} us, ratio {rest_us / parse_us:4.2f}"
        " (a move and two STATUS)"
    )


if __name__ == "__main__":
    main()
