"""Settings under the control lock, over the real processes (board emulator, vehicle, controller).

A ground station holds control and HOLDs a level point; another one, refused MOVE, tries to
recalibrate joint 1, raise the tilt limit and stop the status stream: all refused, nothing saved,
nothing moved, the status still streaming. The controller itself may not recalibrate while it
holds either; once the arm is at rest the change is taken and moves nothing.
"""

from __future__ import annotations

import time
from typing import Any

import pytest

from payload_ctrl.kinematics.arm import TICK_RAD
from sitl_scripts.ground_station import FRAME_LEVEL, MAGNET_KEEP, MAV_CMD_PAYLOAD_CONTROL
from tests.system.conftest import MakeSystem
from tests.system.harness import ARM_COMPID, Station, joints_close, wait_for

pytestmark = pytest.mark.slow

HOLD, STOP, SET_MESSAGE_INTERVAL = 47101, 47103, 511
STATUS_ID = 54101
ACCEPTED, DENIED, REASON_NOT_IN_CONTROL = 0, 2, 12
HOLDING, IDLE = 4, 2


def param_set(station: Station, name: str, value: float, text: str = "") -> float:
    """PARAM_SET as ``station``: the PARAM_VALUE's value, once it (and ``text``, a STATUSTEXT
    expected with it; STATUSTEXT is rate-limited, so it may come a little later) arrived."""
    station.pump(0.2)  # what was already on its way is not the answer
    start = len(station.received)
    station.link.mav.param_set_send(1, ARM_COMPID, name.encode(), value, 9)

    def answer() -> Any:
        got = station.received[start:]
        reply = next((m for m in got if m.get_type() == "PARAM_VALUE" and m.param_id == name), None)
        said = not text or any(m.get_type() == "STATUSTEXT" and m.text == text for m in got)
        return reply if said else None

    return float(wait_for(f"{name} answered", answer, 5.0, lambda: station.pump(0.05)).param_value)


def test_a_sender_not_in_control_changes_no_setting_and_a_hold_is_never_recalibrated(
    make_system: MakeSystem,
):
    system = make_system()
    gcs = system.gcs
    assert gcs is not None
    observer = system.observer()
    config = system.folder / "payload-ctrl.toml"
    written = config.read_text(encoding="utf-8")
    assert gcs.run("control", MAV_CMD_PAYLOAD_CONTROL, (1.0,)).result == ACCEPTED
    hold = gcs.run("hold", HOLD, (FRAME_LEVEL, MAGNET_KEEP, 0, 0, 0.10, 0.0, 0.26))
    assert hold is not None and hold.result == ACCEPTED
    observer.wait_status("HOLDING", lambda s: s.arm_state == HOLDING, 5.0)
    intruder = system.station(sysid=254, compid=190, second_link=True)
    intruder.target = (1, ARM_COMPID)
    intruder.pump(0.5)

    assert (
        param_set(intruder, "ARM_J1_ZERO_TICK", 612.0, "ARM_J1_ZERO_TICK: 255/190 in control")
        == 512.0
    )
    assert param_set(intruder, "TILT_MAX_DEG", 55.0, "TILT_MAX_DEG: 255/190 in control") == 30.0
    ack = intruder.run("status off", SET_MESSAGE_INTERVAL, (STATUS_ID, -1.0))
    assert ack is not None and (ack.result, ack.result_param2) == (DENIED, REASON_NOT_IN_CONTROL)
    n = len(observer.statuses)
    observer.pump(1.0)
    assert len(observer.statuses) - n >= 5  # still ~10 Hz for everyone

    # the controller itself: not while holding
    refusal = "ARM_J1_ZERO_TICK: not at rest: holding a point"
    assert param_set(gcs, "ARM_J1_ZERO_TICK", 612.0, refusal) == 512.0
    assert config.read_text(encoding="utf-8") == written
    system.check_alive()

    # at rest, the change is taken, saved, and moves nothing
    assert gcs.run("stop", STOP, ()).result == ACCEPTED
    before = observer.wait_status("IDLE", lambda s: s.arm_state == IDLE, 5.0)
    t0 = time.time()
    assert param_set(gcs, "ARM_J1_ZERO_TICK", 612.0) == 612.0
    assert "zero_tick = 612.0" in config.read_text(encoding="utf-8")
    assert config.read_text(encoding="utf-8").startswith(written.rstrip("\n"))  # theirs, kept
    shifted = [before.joints[0] - 100 * TICK_RAD, *before.joints[1:]]
    after = observer.wait_status(
        "the joints re-read", lambda s: joints_close(s.joints, shifted), 3.0
    )
    goal = [before.joints_goal[0] - 100 * TICK_RAD, *before.joints_goal[1:]]
    assert joints_close(after.joints_goal, goal)
    t1 = time.time()
    wait_for("the board recording to pass the window", lambda: system.board_recorded_up_to(t1),
             3.0, lambda: observer.pump(0.05))  # fmt: skip
    assert system.commands_sent_between(t0, t1) == []
    system.check_alive()
