"""The capture cycle end to end: ground station, vehicle, controller, pty, emulated board."""

from __future__ import annotations

import pytest

from payload_ctrl.app.recording import FROM_BOARD
from payload_ctrl.app.replay import replay
from payload_ctrl.board.protocol import MagnetOp, MagnetReport
from payload_ctrl.board.reports import StatusReport
from payload_ctrl.config import default_config
from sitl_scripts.ground_station import capture
from tests.system.conftest import MakeSystem
from tests.system.harness import magnet_ops

pytestmark = pytest.mark.slow

STEPS = [
    "take control",
    "above the target",
    "descend and grab",
    "lift",
    "park",
    "release",
    "give control back",
]


def test_the_capture_cycle_completes_with_the_magnet_on_then_off(make_system: MakeSystem):
    system = make_system()
    gcs = system.gcs
    assert gcs is not None

    assert capture(gcs, (0.10, 0.0, 0.28))

    acks = [(e.detail["name"], e.detail["result"]) for e in gcs.timeline if e.what == "ack"]
    assert acks == [(name, "ACCEPTED") for name in STEPS]
    # the status mirror: the magnet is ON when the release is sent, OFF at the end
    magnet_seen = None
    magnet_at: dict[str, str | None] = {}
    for e in gcs.timeline:
        if e.what == "state":
            magnet_seen = e.detail["magnet"]
        elif e.what == "command":
            magnet_at[e.detail["name"]] = magnet_seen
    assert magnet_at["take control"] != "ON"
    assert magnet_at["lift"] in ("MAGNETISING", "ON")
    assert magnet_at["park"] == "ON"
    assert magnet_at["release"] == "ON"
    assert magnet_seen == "OFF"
    system.check_alive()

    system.assert_recorded(gcs)
    board = system.recorded_board()
    ops = [
        op
        for op in magnet_ops([m for _, d, m in board if d != FROM_BOARD])
        if op is not MagnetOp.KEEP
    ]
    assert ops == [MagnetOp.GRAB, MagnetOp.RELEASE]
    reported = [m.magnet for _, d, m in board if d == FROM_BOARD and isinstance(m, StatusReport)]
    assert MagnetReport.ON in reported
    assert reported[-1] is MagnetReport.OFF


def test_the_recorded_capture_replays_with_the_same_decisions(make_system: MakeSystem):
    system = make_system()
    assert system.gcs is not None and capture(system.gcs, (0.10, 0.0, 0.28))
    system.close()  # the controller flushes its recording as it stops
    result = replay(system.stem, default_config())
    assert result.first_divergence is None, result.first_divergence
    assert result.board["recorded"] == result.board["reproduced"] == result.board["matched"] > 0
    assert result.answers["matched"] == result.answers["recorded"] >= len(STEPS)
    assert result.internal_errors == 0
