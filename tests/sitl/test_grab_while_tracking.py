"""A grab (magnet change) during an intercept keeps feeding the track: the arm follows on."""

from __future__ import annotations

import math

from payload_ctrl.core.events import (
    MagnetAction,
    MagnetRequest,
    MagnetState,
    TargetFrame,
    TargetRefused,
    TargetUpdate,
)
from payload_ctrl.estimation.synthetic import Sway
from sitl_scripts.closed_loop import VEHICLE_CLOCK_OFFSET_S
from sitl_scripts.scenarios import GCS, VISION, booted


def test_target_updates_during_a_grab_are_taken_and_followed():
    sim = booted(Sway(roll_amp_rad=0.0, pitch_amp_rad=0.0, yaw_rate_rad_s=0.0, yaw0_rad=0.0))
    point = [0.10, 0.0, 0.24]

    def stream(seconds: float, drift_m_s: float = 0.0) -> None:
        end = sim.now + seconds
        while sim.now < end:
            point[1] += drift_m_s * 0.05
            stamp = sim.now + VEHICLE_CLOCK_OFFSET_S
            sim.send(TargetUpdate(VISION, TargetFrame.LEVEL, (point[0], point[1], point[2]), stamp))
            sim.run_until(sim.now + 0.05)

    stream(2.0)
    start = len(sim.outputs)
    sim.send(MagnetRequest(2, GCS, MagnetAction.GRAB))
    stream(1.5, drift_m_s=0.04)  # the object moves 6 cm while the magnet comes on
    assert sim.core.magnet_state is MagnetState.ON
    busy = [o for _, o in sim.outputs[start:] if isinstance(o, TargetRefused)]
    assert busy == []
    stream(0.5)
    assert math.dist(sim.magnet_in_level_frame(), point) < 0.01
