"""A grab during an intercept: it keeps feeding the track, magnetises once the intercept has a goal
on the target (or fails), and is judged while the magnet stays on."""

from __future__ import annotations

import math

from payload_ctrl.app.snapshot import arm_status_snapshot
from payload_ctrl.core.events import (
    MagnetAction,
    MagnetCommandOut,
    MagnetRequest,
    MagnetState,
    MoveRequest,
    Refusal,
    RequestState,
    RequestUpdate,
    StopRequest,
    TargetFrame,
    TargetRefused,
    TargetUpdate,
)
from payload_ctrl.core.grab import GRAB_CAPTURE_RADIUS_M
from payload_ctrl.core.tracking import GRAB_ON_TARGET_WAIT_S
from payload_ctrl.estimation.synthetic import Sway
from payload_ctrl.mavlink.status import PayloadStatusFlags
from sitl_scripts.closed_loop import VEHICLE_CLOCK_OFFSET_S, ClosedLoop
from sitl_scripts.scenarios import GCS, VISION, booted


def drifting(sim: ClosedLoop, point: list[float], seconds: float, drift_m_s: float) -> None:
    """Stream ``point`` (LEVEL) at 20 Hz for ``seconds``, moving it along y at ``drift_m_s``."""
    end = sim.now + seconds
    while sim.now < end:
        point[1] += drift_m_s * 0.05
        stamp = sim.now + VEHICLE_CLOCK_OFFSET_S
        sim.send(TargetUpdate(VISION, TargetFrame.LEVEL, (point[0], point[1], point[2]), stamp))
        sim.run_until(sim.now + 0.05)


def magnetising_on_a_target() -> tuple[ClosedLoop, list[float], int]:
    """A grab (request 2) on a still streamed target, run until the magnet is commanded: the
    loop, the target (LEVEL, m; change it to move it) and the outputs' index at the grab."""
    sim = booted(Sway(roll_amp_rad=0.0, pitch_amp_rad=0.0, yaw_rate_rad_s=0.0, yaw0_rad=0.0))
    point = [0.10, 0.05, 0.24]
    drifting(sim, point, 2.0, 0.0)
    start = len(sim.outputs)
    sim.send(MagnetRequest(2, GCS, MagnetAction.GRAB))
    while not any(isinstance(o, MagnetCommandOut) for _, o in sim.outputs[start:]):
        drifting(sim, point, 0.05, 0.0)
    return sim, point, start


def test_target_updates_during_a_grab_are_taken_and_followed():
    sim = booted(Sway(roll_amp_rad=0.0, pitch_amp_rad=0.0, yaw_rate_rad_s=0.0, yaw0_rad=0.0))
    point = [0.10, 0.0, 0.24]
    drifting(sim, point, 2.0, 0.0)
    start = len(sim.outputs)
    sim.send(MagnetRequest(2, GCS, MagnetAction.GRAB))
    drifting(sim, point, 1.5, 0.04)  # the object moves 6 cm while the magnet comes on
    assert sim.core.magnet_state is MagnetState.ON
    busy = [o for _, o in sim.outputs[start:] if isinstance(o, TargetRefused)]
    assert busy == []
    # stopped at once: the aim (the track's model set) keeps the drift's velocity a while and
    # passes the point (10.5 mm at most, 0.3-0.5 s after), within the capture radius throughout
    worst = 0.0
    for _ in range(10):
        drifting(sim, point, 0.1, 0.0)
        worst = max(worst, math.dist(sim.magnet_in_level_frame(), point))
    assert worst < GRAB_CAPTURE_RADIUS_M
    assert math.dist(sim.magnet_in_level_frame(), point) < 0.01
    grab = [o for _, o in sim.outputs[start:] if isinstance(o, RequestUpdate) and o.request_id == 2]
    assert grab[-1].state is RequestState.DONE, "a grab that kept up with its target is done"
    assert grab[-1].text.startswith("on the target: the magnet, on, came ")


def test_a_grab_in_an_intercept_waits_for_a_goal_on_the_target_and_fails_when_none_comes():
    sim = booted(Sway(roll_amp_rad=0.0, pitch_amp_rad=0.0, yaw_rate_rad_s=0.0, yaw0_rad=0.0))
    far = (0.60, 0.0, 0.24)  # out of the arm's reach: every re-solve is refused

    def stream(seconds: float, point: tuple[float, float, float]) -> None:
        end = sim.now + seconds
        while sim.now < end:
            sim.send(
                TargetUpdate(VISION, TargetFrame.LEVEL, point, sim.now + VEHICLE_CLOCK_OFFSET_S)
            )
            sim.run_until(sim.now + 0.05)

    stream(1.0, far)
    start = len(sim.outputs)
    sim.send(MagnetRequest(2, GCS, MagnetAction.GRAB))
    stream(GRAB_ON_TARGET_WAIT_S + 0.5, far)
    updates = [o for _, o in sim.outputs[start:] if isinstance(o, RequestUpdate)]
    assert updates[-1].state is RequestState.FAILED
    assert sim.core.magnet_state is not MagnetState.ON
    sent = [o for _, o in sim.outputs[start:] if isinstance(o, MagnetCommandOut)]
    assert sent == [], "the magnet was never switched beside the object"


def test_a_grab_whose_target_is_away_when_the_magnet_comes_on_is_done_when_the_arm_meets_it():
    """An EPM that is on takes what it touches: the magnet comes on while the object is out of
    reach, stays on, and the grab is done once the arm is on it again, within its wait."""
    sim, point, start = magnetising_on_a_target()
    point[0] = 0.60  # out of reach while the magnet comes on
    drifting(sim, point, 1.5, 0.0)
    assert sim.core.magnet_state is MagnetState.ON
    grab = [o for _, o in sim.outputs[start:] if isinstance(o, RequestUpdate) and o.request_id == 2]
    assert grab[-1].state is RequestState.IN_PROGRESS, "not judged off the object: it waits"
    point[0] = 0.10  # back within reach: the intercept meets it
    drifting(sim, point, 1.5, 0.0)
    grab = [o for _, o in sim.outputs[start:] if isinstance(o, RequestUpdate) and o.request_id == 2]
    assert grab[-1].state is RequestState.DONE, grab[-1].text
    assert math.dist(sim.magnet_in_level_frame(), point) < GRAB_CAPTURE_RADIUS_M
    switched = [o.action for _, o in sim.outputs[start:] if isinstance(o, MagnetCommandOut)]
    assert switched == [MagnetAction.GRAB], "one magnet command: it stayed on"


def test_a_grab_whose_target_stays_away_fails_missed_and_keeps_the_magnet_on():
    """The target leaves the arm's reach after the magnet was commanded and stays away: the
    magnet is on, holding nothing, when the grab's wait ends. The grab says so and the magnet
    stays on; a grab then, the target tracked, holds it on the target again and judges it anew,
    with no magnet command (the EPM, on, takes what it touches)."""
    sim, point, start = magnetising_on_a_target()
    point[0] = 0.60  # gone: far out of reach for the rest of the grab's wait
    drifting(sim, point, GRAB_ON_TARGET_WAIT_S, 0.0)
    assert sim.core.magnet_state is MagnetState.ON
    grab = [o for _, o in sim.outputs[start:] if isinstance(o, RequestUpdate) and o.request_id == 2]
    assert (grab[-1].state, grab[-1].refusal) == (RequestState.FAILED, Refusal.MISSED)
    assert "grab missed" in grab[-1].text
    away_mm = float(grab[-1].text.split(" was at best ")[1].split(" mm")[0])
    assert away_mm > GRAB_CAPTURE_RADIUS_M * 1e3
    switched = [o.action for _, o in sim.outputs[start:] if isinstance(o, MagnetCommandOut)]
    assert switched == [MagnetAction.GRAB], "nothing but an explicit release turns it off"
    published = arm_status_snapshot(sim.core.status(sim.now)).flags
    assert PayloadStatusFlags.GRAB_MISSED in published, "a ground station sees the miss in PC_FLAGS"

    mark = len(sim.outputs)
    sim.send(MagnetRequest(3, GCS, MagnetAction.GRAB))  # still away: judged anew, and missed
    drifting(sim, point, GRAB_ON_TARGET_WAIT_S, 0.0)
    again = [o for _, o in sim.outputs[mark:] if isinstance(o, RequestUpdate)]
    assert again[0].state is RequestState.IN_PROGRESS, "not answered done: nothing is under it"
    assert (again[-1].state, again[-1].refusal) == (RequestState.FAILED, Refusal.MISSED)
    mark = len(sim.outputs)
    sim.send(MoveRequest(9, GCS, TargetFrame.LEVEL, (0.1, 0.0, 0.2), MagnetAction.GRAB, False))
    moved = [o for _, o in sim.outputs[mark:] if isinstance(o, RequestUpdate)]
    assert (moved[-1].state, moved[-1].refusal) == (RequestState.REFUSED, Refusal.MISSED), (
        "a move's grab, the magnet on, would be a no-op reported done"
    )

    point[0] = 0.10  # back within reach
    mark = len(sim.outputs)
    sim.send(MagnetRequest(4, GCS, MagnetAction.GRAB))
    drifting(sim, point, 2.0, 0.0)
    again = [o for _, o in sim.outputs[mark:] if isinstance(o, RequestUpdate)]
    assert again[-1].state is RequestState.DONE and "on the target" in again[-1].text
    assert math.dist(sim.magnet_in_level_frame(), point) < GRAB_CAPTURE_RADIUS_M
    sent = [o for _, o in sim.outputs[mark:] if isinstance(o, MagnetCommandOut)]
    assert sent == [], "the magnet was on: no command, no cycle, no duty budget spent"
    assert sim.core.magnet_state is MagnetState.ON
    assert PayloadStatusFlags.GRAB_MISSED not in arm_status_snapshot(sim.core.status(sim.now)).flags


def test_a_grab_stopped_with_its_magnet_on_refuses_the_next_grab_until_a_release():
    """A STOP while the magnet, on, waits for the object ends the grab unjudged: the magnet is
    on holding nothing as far as the arm can tell, and a grab now would be answered done."""
    sim, point, start = magnetising_on_a_target()
    point[0] = 0.60  # out of reach: the grab waits with the magnet on
    drifting(sim, point, 1.5, 0.0)
    assert sim.core.magnet_state is MagnetState.ON
    sim.send(StopRequest(3, GCS))
    grab = [o for _, o in sim.outputs[start:] if isinstance(o, RequestUpdate) and o.request_id == 2]
    assert grab[-1].state is RequestState.FAILED
    mark = len(sim.outputs)
    sim.send(MagnetRequest(4, GCS, MagnetAction.GRAB))
    again = [o for _, o in sim.outputs[mark:] if isinstance(o, RequestUpdate)]
    assert (again[-1].state, again[-1].refusal) == (RequestState.REFUSED, Refusal.MISSED)


def test_a_grab_whose_target_is_lost_while_the_magnet_comes_on_is_missed_not_judged():
    """Nothing says where the object is while the magnet is on: the arm cannot say it holds
    it, so the grab is not answered done (a mission would fly on believing it holds it)."""
    sim, _, start = magnetising_on_a_target()
    sim.run_until(sim.now + GRAB_ON_TARGET_WAIT_S)  # the vision node falls silent: no intercept
    assert sim.core.magnet_state is MagnetState.ON
    grab = [o for _, o in sim.outputs[start:] if isinstance(o, RequestUpdate) and o.request_id == 2]
    assert (grab[-1].state, grab[-1].refusal) == (RequestState.FAILED, Refusal.MISSED)
    assert "not judged" in grab[-1].text
