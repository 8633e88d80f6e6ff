"""The firmware's own travel-limit check at its exact edges: the limit tick is taken, one past it
is refused (the redundant check behind the companion's, thesis 4.2)."""

import pytest

from mcu_emulator.board import BoardModel
from mcu_emulator.firmware import FirmwareConfig
from payload_ctrl.board.protocol import ArmCommand, MagnetOp, RefusalReason
from payload_ctrl.board.reports import RefusalReport
from tests.emulator.sim import SimCompanion

CONFIG = FirmwareConfig.for_arm()
PARK = CONFIG.park_ticks


def _parked() -> SimCompanion:
    sim = SimCompanion(BoardModel(start_ticks=PARK))
    sim.run(0.1)
    return sim


def _goal(servo: int, tick: int) -> tuple[int, int, int]:
    goal = list(PARK)
    goal[servo] = tick
    return (goal[0], goal[1], goal[2])


@pytest.mark.parametrize("servo", range(3))
@pytest.mark.parametrize("upper", [False, True])
def test_the_limit_tick_is_taken_and_one_past_it_refused(servo, upper):
    lo, hi = CONFIG.limits_ticks[servo]
    edge, past = (hi, hi + 1) if upper else (lo, lo - 1)
    sim = _parked()
    if 0 <= past <= 1023:
        sim.send(ArmCommand(7, _goal(servo, past), (0, 0, 0), MagnetOp.KEEP))
        sim.run(0.05)
        assert RefusalReport(7, RefusalReason.OUTSIDE_LIMITS, servo + 1) in sim.refusals()
    sim.send(ArmCommand(8, _goal(servo, edge), (0, 0, 0), MagnetOp.KEEP))
    sim.run(0.05)
    assert not [r for r in sim.refusals() if r.seq == 8]
    assert sim.last_status().last_seq == 8
