"""The grab of a capture mission in simulated time, seeded: gusts, vision noise, dropouts, latency.

The vehicle (``sitl_scripts.flight`` in seeded gusty wind) flies from ``approach_m`` to its grab
waypoint over the object and hovers there against the gusts; its attitude drives the closed loop
of controller core, emulated board and arm (``ClosedLoop``). The vision source
(``sitl_scripts.vision.VisionSource``) adds its noise, dropouts and latency.
As in the mission, the grab (MAV_CMD_DO_GRIPPER) comes ``hold_s`` after the vehicle reaches the
waypoint, and is asked again each time the arm answers FAILED (it was never on the object in its
wait, or, MISSED, the magnet came on beside it: then released first) until ``grab_window_s`` is
over (the ArduPilot plan's NAV_SCRIPT_TIME hold; a PX4 plan's DO_GRIPPER gets one attempt within
``MIS_PD_TO``). The grab counts when the magnet is within ``capture_radius_m`` of the object's
point when the board reports it ON and the arm answers the grab done (ACCEPTED).

- ``compensate=True``: this controller: the vision node streams the object in LOCAL_NED (as
  ``sitl_scripts.vision`` does) and the vehicle its LOCAL_POSITION_NED; the core holds the
  point against the vehicle's motion and tilt.
- ``compensate=False``: the thesis: at arrival, one move to the latest fix solved for level
  flight (taken as the arm-base frame), nothing after.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import NamedTuple

from payload_ctrl.core.events import (
    MagnetAction,
    MagnetRequest,
    MagnetState,
    MoveRequest,
    Refusal,
    RequestState,
    RequestUpdate,
    TargetFrame,
    TargetUpdate,
    VehiclePosition,
)
from payload_ctrl.vectors import Vec3
from sitl_scripts.closed_loop import VEHICLE_CLOCK_OFFSET_S
from sitl_scripts.flight import Quadcopter, Wind
from sitl_scripts.mission_plan import GRAB_POINT_M, GRAB_WINDOW_S, grab_position
from sitl_scripts.scenarios import GCS, VISION, booted
from sitl_scripts.vision import VisionSource


@dataclass
class FlightMotion:
    """A ``Quadcopter`` as the closed loop's ``Motion``: stepped up to each ``at(t)``."""

    quad: Quadcopter
    dt_s: float = 0.002
    _t: float = 0.0

    def at(self, t: float) -> tuple[Vec3, Vec3]:
        while self._t + self.dt_s <= t:
            self.quad.step(self.dt_s)
            self._t += self.dt_s
        q = self.quad
        return (q.roll_rad, q.pitch_rad, q.yaw_rad), q.rates_rad_s


class CaptureFigures(NamedTuple):
    captured: bool
    arrival_to_grab_s: float
    """From reaching the waypoint to the grab the arm answered done (s); inf when none was."""
    distance_m: float
    """Magnet to the object's point at that grab's magnet ON (m); inf when none."""
    attempts: int = 1
    """Grabs asked for: one more after each the arm answered FAILED."""
    missed: int = 0
    """Of those, the ones answered MISSED (the magnet on beside the object, then released)."""


def _relative_level(quad: Quadcopter, object_ned_m: Vec3) -> Vec3:
    """The object seen from the arm base (at the vehicle's centre here), in the level frame."""
    d = [o - p for o, p in zip(object_ned_m, quad.position_m, strict=True)]
    c, s = math.cos(quad.yaw_rad), math.sin(quad.yaw_rad)
    return (c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2])


def capture_grab(
    seed: int,
    compensate: bool,
    approach_m: Vec3 = (-1.5, 0.0, 0.0),
    hold_s: float = 1.0,
    capture_radius_m: float = 0.015,
    vision_hz: float = 20.0,
    position_hz: float = 30.0,
    grab_window_s: float = GRAB_WINDOW_S,
) -> CaptureFigures:
    """One seeded capture: wind, gusts, vision noise / dropouts / latency drawn from ``seed``."""
    rng = random.Random(seed)
    heading = rng.uniform(-math.pi, math.pi)
    wind = Wind(
        (rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0), 0.0),
        rng.uniform(0.2, 0.8),
        seed=seed,
    )
    # the waypoint puts the object at the arm's grab point (GRAB_POINT_M), as the mission does
    obj: Vec3 = (0.0, 0.0, 0.0)
    waypoint: Vec3 = (*grab_position(obj, heading), obj[2] - GRAB_POINT_M[2])
    start = (waypoint[0] + approach_m[0], waypoint[1] + approach_m[1], waypoint[2])
    quad = Quadcopter(position_m=start, armed=True, landed=False, yaw_rad=heading, wind=wind)
    quad.hold_here()
    sim = booted(FlightMotion(quad), seed=seed)  # the vehicle hovers at the start meanwhile
    motion = sim.sway
    assert isinstance(motion, FlightMotion)
    vision = VisionSource(
        obj,
        noise_m=rng.uniform(0.002, 0.006),
        dropout=rng.uniform(0.0, 0.2),
        latency_s=rng.uniform(0.02, 0.08),
        view_m=2.0,
        seed=seed,
    )
    quad.setpoint_m = waypoint
    t0 = sim.now
    arrived: float | None = None
    grab_at = math.inf  # when the next grab is asked for (s)
    grab_sent = moved = releasing = busy = False
    grab_id, attempts, missed, seen = 2, 0, 0, 0
    next_frame = next_position = sim.now
    latest: Vec3 | None = None  # the thesis's latest fix (level frame)
    end = t0 + 8.0  # to arrive
    while sim.now < end:
        sim.run_until(sim.now + 0.005)
        clock = sim.now + VEHICLE_CLOCK_OFFSET_S
        if compensate and sim.now >= next_position:  # LOCAL_POSITION_NED
            next_position += 1.0 / position_hz
            sim.send(VehiclePosition(clock, quad.position_m, quad.velocity_m_s))
        if sim.now >= next_frame:
            next_frame += 1.0 / vision_hz
            rel = _relative_level(quad, obj)
            if math.hypot(rel[0], rel[1]) <= vision.view_m:
                # the node turns what the camera sees into LOCAL_NED with the vehicle's pose;
                # the thesis takes it relative, as the arm frame
                vision.observe_point(sim.now, obj if compensate else rel)
        for stamp, fix in vision.due(sim.now):
            if compensate:
                stamp_v = stamp + VEHICLE_CLOCK_OFFSET_S
                sim.send(TargetUpdate(VISION, TargetFrame.LOCAL_NED, fix, stamp_v))
            latest = fix
        if arrived is None and quad.distance_to(waypoint) < 0.1:
            arrived = sim.now
            grab_at = arrived + hold_s
            end = grab_at + grab_window_s
        if arrived is not None and not compensate and not moved and latest is not None:
            # the thesis: the latest fix at arrival, solved once for level flight (arm frame)
            sim.send(MoveRequest(1, GCS, TargetFrame.BODY_FRD, latest, hold=False))
            moved = True
        if not grab_sent and sim.now >= grab_at:
            seen = len(sim.outputs)  # an answer can come at once (a refusal)
            sim.send(MagnetRequest(grab_id, GCS, MagnetAction.GRAB))
            grab_sent = True
            attempts += 0 if busy else 1
        if grab_sent:
            ended = next(
                (
                    o
                    for _, o in sim.outputs[seen:]
                    if isinstance(o, RequestUpdate)
                    and o.request_id == grab_id
                    and o.state is not RequestState.IN_PROGRESS
                ),
                None,
            )
            seen = len(sim.outputs)
            busy = ended is not None and ended.state is RequestState.BUSY
            if busy:  # TEMPORARILY_REJECTED (the thesis's move still running): ask again soon
                grab_id += 1
                grab_sent = False
                grab_at = sim.now + 0.1
            elif ended is not None and ended.state is RequestState.DONE:
                assert arrived is not None and sim.core.magnet_state is MagnetState.ON
                distance = math.dist(sim.magnet_in_level_frame(), _relative_level(quad, obj))
                return CaptureFigures(
                    distance <= capture_radius_m, sim.now - arrived, distance, attempts, missed
                )
            elif ended is not None:
                # FAILED (or REFUSED): the arm was never on the object in its wait, or the magnet
                # came on beside it (MISSED, the magnet on holding nothing): the capture script
                # releases that and asks again while the mission holds
                grab_id += 1
                grab_sent = False
                grab_at = sim.now
                if ended.refusal is Refusal.MISSED:
                    missed += 1
                    sim.send(MagnetRequest(grab_id, GCS, MagnetAction.RELEASE))
                    grab_id += 1
                    grab_at = math.inf
                    releasing = True
        if releasing and sim.core.magnet_state is MagnetState.OFF:
            releasing = False
            grab_at = sim.now
    return CaptureFigures(False, math.inf, math.inf, attempts, missed)
