"""A status sent after a command's final answer is never older than that answer.

The component's status comes from a snapshot of the core the process takes every 0.1 s; a move
that is ACCEPTED (arrived) must not be followed by statuses still saying MOVING (nor an ACCEPTED
release by "DEMAGNETISING"), however the answer falls in that period.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from payload_ctrl.core.events import ArmState
from payload_ctrl.mavlink.ids import MSG_ID_PAYLOAD_ARM_STATUS
from tests.app.parked import arrived_status, parked_process

MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_PAYLOAD_MOVE = 47100


def test_statuses_after_the_accepted_answer_show_the_arrival(tmp_path: Path):
    with parked_process(tmp_path) as parked:
        fast = parked.mav.command_long_encode(
            1, 50, MAV_CMD_SET_MESSAGE_INTERVAL, 0, MSG_ID_PAYLOAD_ARM_STATUS, 10_000, 0, 0, 0, 0, 0
        )  # a status every 10 ms
        parked.sock.sendto(fast.pack(parked.mav), ("127.0.0.1", parked.port))
        parked.send_move(0.05, 0.0, 0.25)
        assert parked.step_until(lambda: bool(parked.arm_commands()))
        assert parked.step_until(lambda: parked.process.core.arm_state is ArmState.MOVING)
        parked.received()
        # The snapshot was just taken: the arrival falls early in its 0.1 s period.
        t = time.monotonic()
        parked.process._next_snapshot_s = -1.0
        parked.process.step(t)
        os.write(parked.master, arrived_status(parked.arm_commands()[-1]))
        time.sleep(0.01)
        for k in range(1, 9):  # 80 ms of steps, inside that period
            parked.process.step(t + 0.01 * k)
            time.sleep(0.002)
        seen = parked.received()
    acks = [
        i
        for i, m in enumerate(seen)
        if m.get_type() == "COMMAND_ACK" and m.command == MAV_CMD_PAYLOAD_MOVE and m.result == 0
    ]
    assert acks, [m.get_type() for m in seen]
    after = [m for m in seen[acks[0] :] if m.get_type() == "PAYLOAD_ARM_STATUS"]
    assert after, "no status after the answer"
    assert all(m.arm_state != ArmState.MOVING for m in after), [m.arm_state for m in after]
