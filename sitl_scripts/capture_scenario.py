"""The grab of a capture mission in simulated time, seeded, under a ``CaptureCondition``: wind and
Dryden turbulence, the autopilot (ArduPilot or PX4 shaping and gains), the position source, the
object (still, drifting, on a deck) and the vision source's noise, dropouts and latency.

The vehicle (``sitl_scripts.flight``, flying on its source's estimate) flies from ``approach_m``
to its grab waypoint over where the object was planned and hovers there; with ``steered`` the
companion (``sitl_scripts.steering``) moves that hover over the object from the vision fixes
(SET_POSITION_TARGET_LOCAL_NED) as soon as the camera sees it, and searches about the waypoint
(``sitl_scripts.search``) while it has not seen it, about the last target once it has lost it
there (``LOST_S``). The vehicle's attitude drives the
closed loop of controller core, emulated board and arm (``ClosedLoop``); the vision source
(``sitl_scripts.vision.VisionSource``) adds its noise, dropouts and latency.
As in the mission, the grab (MAV_CMD_DO_GRIPPER) comes ``hold_s`` after the vehicle reaches the
waypoint, or begins a search short of it (ArduPilot's capture script: once the arm says it is
steadily on the object, too, ON_TARGET), and is asked again each time the arm answers FAILED (no
goal on the object in its wait, or, MISSED, the magnet, on, never on it: held on it again) until
``grab_window_s`` is over (the ArduPilot plan's NAV_SCRIPT_TIME hold; a PX4 plan's DO_GRIPPER gets
one attempt within ``MIS_PD_TO``). The magnet takes the object the first moment it is within
``capture_radius_m`` (``CAPTURE_RADIUS_M``) of the object's point (``magnet_to_object_m``) while the
emulated EPM is ON (it is then a permanent magnet: it takes what it touches), and lets it go at a
release; the grab counts when the arm answers it done (ACCEPTED) with the object taken. The object
taken hangs on the magnet (the camera sees it there) until a release lets it fall back onto its
surface, where it was carried to.

- ``compensate=True``: this controller: the vision node streams the object in LOCAL_NED (the
  vehicle's estimate plus what the camera sees), or with ``vision_frame="level"`` in the level
  frame at the arm base, and the vehicle its LOCAL_POSITION_NED; the core holds the point against
  the vehicle's motion and tilt.
- ``compensate=False``: the thesis: at arrival, one move to the latest fix solved for level
  flight (taken as the arm-base frame), nothing after.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import NamedTuple, Protocol

from mcu_emulator.epm import Epm
from payload_ctrl.board.protocol import MagnetReport
from payload_ctrl.config import Config, default_config
from payload_ctrl.config.keys import config_with
from payload_ctrl.core.events import (
    ArmState,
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
from sitl_scripts.closed_loop import VEHICLE_CLOCK_OFFSET_S, ClosedLoop
from sitl_scripts.deck import SEA_STATE_HS_M, Deck, Drift
from sitl_scripts.dryden import intensities
from sitl_scripts.flight import HOLD_GAINS, Quadcopter, Wind
from sitl_scripts.mission_plan import GRAB_POINT_M, GRAB_SETTLE_S, GRAB_WINDOW_S, grab_position
from sitl_scripts.position_source import SOURCES, PositionSource
from sitl_scripts.scenarios import GCS, VISION, booted
from sitl_scripts.search import LOST_S, SEARCH_NEAR_M, Spiral, track_spacing
from sitl_scripts.steering import OuterLoop, Steering
from sitl_scripts.vision import VisionSource

TURBULENCE_W20 = {"light": 1.0, "moderate": 2.0}
"""The wind at 20 ft whose low-altitude intensity each level takes, as a multiple of the mean:
light is the mean wind's own (sigma_w = 0.1 W20), moderate twice it (the handbook's light and
moderate W20, 15 and 30 kt, are a factor 2 apart)."""
ARRIVED_M = 0.3
"""The waypoint is reached within this (m): the simulated autopilot's acceptance radius."""
DECK_DOWN_M = -2.0
"""The deck's mean height (m, NED) over the flight model's ground: a vehicle following the
heave over it never meets that ground (which would land it)."""
CAPTURE_CONFIG = config_with(default_config(), "control.grab_waits_for_target", True)
"""The controller's configuration on a capture mission: a DO_GRIPPER that comes before the camera
has seen the object waits for it (docs/missions.md)."""


def capture_config(cond: CaptureCondition) -> Config:
    """This controller's configuration for ``cond``: ``CAPTURE_CONFIG``, with the target noise
    of a camera noisier than the shipped one (``control.target_noise_m``) as a user sets it."""
    shipped = CAPTURE_CONFIG.control.target_noise_m
    if cond.vision_noise_m <= shipped:
        return CAPTURE_CONFIG
    return config_with(CAPTURE_CONFIG, "control.target_noise_m", cond.vision_noise_m)


CAMERA_VIEW_M = 2.0
"""How far (m, horizontally) from the vehicle the capture's camera sees the object."""
SEARCH_AFTER_S = 0.5
"""How long (s) a steered hover near the waypoint that has seen nothing waits before it searches:
ten frames of a 20 Hz camera (a fifth of them dropped at most); each second more lets a drifting
object get 0.3 m farther (1 s: 4 of 500 drifting objects never seen, base 9800000, with the
spiral's turn at 2 m/s^2)."""
CAPTURE_RADIUS_M = 0.015
"""The simulated magnet, on, takes the object when it is within this (m) of the object's point:
the simulation's truth, kept apart from what the controller believes of it (``core.grab``)."""
HOVER_ALTITUDE_M = 3.05
"""The height the turbulence is taken at: the low-altitude model's floor, 10 ft (the capture
hovers lower)."""


@dataclass(frozen=True)
class CaptureCondition:
    """What one row of the capture table flies in (m/s, m, s)."""

    wind_m_s: float = 4.0
    turbulence: str = "moderate"
    source: str = "gps"
    """``gps``, ``rtk`` or ``vision`` (the autopilot's position source)."""
    steered: bool = True
    """The companion steers the hover over the object from the vision fixes."""
    target: str = "still"
    """``still``, ``drift`` (0.3 m/s) or ``deck`` (a small boat, sea state 2-3)."""
    vision_noise_m: float = 0.004
    latency_s: float = 0.03
    autopilot: str = "ardupilot"
    vision_frame: str = "local_ned"
    """How the vision node streams the object to the arm: ``local_ned`` (made with the
    autopilot's estimate, so a GNSS's wander is in it) or ``level`` (relative to the arm base)."""

    def __post_init__(self) -> None:
        if self.turbulence not in TURBULENCE_W20:
            raise ValueError(f"turbulence: one of {sorted(TURBULENCE_W20)}, got {self.turbulence}")
        if self.source not in SOURCES:
            raise ValueError(f"source: one of {sorted(SOURCES)}, got {self.source}")
        if self.target not in ("still", "drift", "deck"):
            raise ValueError(f"target: still, drift or deck, got {self.target}")
        if self.autopilot not in HOLD_GAINS:
            raise ValueError(f"autopilot: one of {sorted(HOLD_GAINS)}, got {self.autopilot}")
        if self.vision_frame not in ("local_ned", "level"):
            raise ValueError(f"vision_frame: local_ned or level, got {self.vision_frame}")
        if not (self.wind_m_s >= 0.0 and self.vision_noise_m >= 0.0 and self.latency_s >= 0.0):
            raise ValueError("wind, vision noise and latency must be >= 0")

    @property
    def label(self) -> str:
        hover = f"{self.source}{'+steer' if self.steered else ''}"
        if self.vision_frame != "local_ned":
            hover += f" {self.vision_frame}"
        return (
            f"{self.autopilot:9} wind {self.wind_m_s:g} {self.turbulence:8} {hover:11}"
            f" {self.target:5} noise {self.vision_noise_m * 1e3:g} mm"
            f" latency {self.latency_s * 1e3:g} ms"
        )


class ObjectMotion(Protocol):
    def at(self, t_s: float) -> Vec3: ...


class Observer(Protocol):
    """Called with the closed loop, the vehicle and the object's point (NED, m)."""

    def __call__(self, sim: ClosedLoop, quad: Quadcopter, obj: Vec3) -> None: ...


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
    """Magnet to the object's point when it took the object (m); at the answer when it never
    did (a grab answered done beside it); inf when none was answered done."""
    attempts: int = 1
    """Grabs asked for: one more after each the arm answered FAILED."""
    missed: int = 0
    """Of those, the ones answered MISSED (the magnet on beside the object; the next grab judges
    it anew, the magnet kept on)."""
    attitude_restarts: int = 0
    """The arm's attitude filter re-initialised after its first sample (time gap, clock jump,
    a run of outliers): 0 in normal flight."""
    hover_error_m: float = math.inf
    """The vehicle's horizontal distance from where it puts the object at the grab point, at
    arrival + ``hold_s`` (m)."""
    sightings: int = 0
    """Frames in which the camera had the object in view (before dropouts): 0, it never saw it
    (the hover too far off), and a grab was a plain magnet command with nothing under it."""


def _relative_level(quad: Quadcopter, object_ned_m: Vec3) -> Vec3:
    """The object seen from the arm base (at the vehicle's centre here), in the level frame."""
    d = [o - p for o, p in zip(object_ned_m, quad.position_m, strict=True)]
    c, s = math.cos(quad.yaw_rad), math.sin(quad.yaw_rad)
    return (c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2])


def _grab_offset_ned(heading_rad: float) -> Vec3:
    """GRAB_POINT_M (level frame) turned to NED for ``heading_rad``."""
    fwd, right, down = GRAB_POINT_M
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    return (c * fwd - s * right, s * fwd + c * right, down)


def _restarts(sim: ClosedLoop) -> int:
    c = sim.core._vehicle.filter.counters()  # the figure the filter keeps
    return c.reset_time_gap + c.reset_clock_jump_back + c.reset_outlier_run


def _object_motion(condition: CaptureCondition, rng: random.Random, seed: int) -> ObjectMotion:
    if condition.target == "drift":
        direction = rng.uniform(-math.pi, math.pi)
        return Drift((0.0, 0.0, 0.0), (0.3 * math.cos(direction), 0.3 * math.sin(direction), 0.0))
    if condition.target == "deck":
        lo = SEA_STATE_HS_M[2][0]
        hi = SEA_STATE_HS_M[3][1]
        return Deck(
            rng.uniform(lo, hi),
            seed=seed,
            centre_m=(0.0, 0.0, DECK_DOWN_M),
            heading_rad=rng.uniform(-math.pi, math.pi),
        )
    return Drift()


def capture_grab(
    seed: int,
    compensate: bool,
    condition: CaptureCondition | None = None,
    approach_m: Vec3 = (-1.5, 0.0, 0.0),
    hold_s: float = GRAB_SETTLE_S,
    capture_radius_m: float = CAPTURE_RADIUS_M,
    vision_hz: float = 20.0,
    position_hz: float = 30.0,
    setpoint_hz: float = 50.0,
    grab_window_s: float = GRAB_WINDOW_S,
    loop: OuterLoop | None = None,
    search_after_s: float = SEARCH_AFTER_S,
    observe: Observer | None = None,
) -> CaptureFigures:
    """One seeded capture under ``condition`` (default ``CaptureCondition()``): the wind's
    direction, gusts, heading, object motion, vision dropouts and noise drawn from ``seed``.
    A steered hover that has no fix ``search_after_s`` after coming within ``SEARCH_NEAR_M``
    of the waypoint searches about it (``sitl_scripts.search``) until the
    camera sees the object.

    With ``observe`` no grab is sent: the mission hovers its window out, ``observe`` called
    each step from when the first grab would have been asked (``bench/bench_grab_timing.py``
    judges the moments a grab could have been sent)."""
    cond = condition or CaptureCondition()
    rng = random.Random(seed)
    heading = rng.uniform(-math.pi, math.pi)
    direction = rng.uniform(-math.pi, math.pi)
    w = cond.wind_m_s
    sigma_uv, _, _ = intensities(HOVER_ALTITUDE_M, w * TURBULENCE_W20[cond.turbulence])
    wind = Wind(
        (w * math.cos(direction), w * math.sin(direction), 0.0),
        sigma_uv,
        HOVER_ALTITUDE_M,
        seed=seed,
    )
    source = PositionSource(SOURCES[cond.source], seed=seed + 7919)
    motion = _object_motion(cond, rng, seed)
    # where the mission put the object: on the ground, or on the deck
    planned: Vec3 = (0.0, 0.0, DECK_DOWN_M if cond.target == "deck" else 0.0)
    offset = _grab_offset_ned(heading)
    # the waypoint puts the planned object at the arm's grab point (GRAB_POINT_M)
    waypoint: Vec3 = (*grab_position(planned, heading), planned[2] - GRAB_POINT_M[2])
    start = (waypoint[0] + approach_m[0], waypoint[1] + approach_m[1], waypoint[2])
    quad = Quadcopter(
        position_m=start,
        armed=True,
        landed=False,
        yaw_rad=heading,
        wind=wind,
        gains=HOLD_GAINS[cond.autopilot],
        source=source,
    )
    e = source.error_m  # the vehicle believes it is at the start
    quad.position_m = (start[0] - e[0], start[1] - e[1], start[2] - e[2])
    quad.hold_here()
    # the vehicle hovers at the start meanwhile; this controller configured for a capture
    # mission (and a camera noisier than the shipped noise as such), the thesis's (which
    # streams no target) as shipped
    sim = booted(FlightMotion(quad), seed=seed, config=capture_config(cond) if compensate else None)
    vision = VisionSource(
        planned,
        noise_m=cond.vision_noise_m,
        dropout=rng.uniform(0.0, 0.2),
        latency_s=cond.latency_s,
        view_m=CAMERA_VIEW_M,
        seed=seed,
    )
    steering = Steering(offset, loop=loop or OuterLoop()) if cond.steered else None
    search: Spiral | None = None
    quad.setpoint_m = waypoint
    t0 = sim.now
    arrived: float | None = None
    near: float | None = None  # when the vehicle first came within SEARCH_NEAR_M of the waypoint
    # (a search may also begin from the arrival at a steered aim elsewhere)
    hover_error = math.inf
    grab_at = math.inf  # when the next grab is asked for (s)
    grab_sent = moved = releasing = busy = False
    grab_id, attempts, missed, seen = 2, 0, 0, 0
    taken_at_m: float | None = None  # the object is on the magnet (taken this far from it)
    dropped_m = (0.0, 0.0)  # where a release let it fall, from its own motion (north, east m)
    script_waits = compensate and cond.autopilot == "ardupilot"
    sightings = 0
    next_frame = next_position = next_setpoint = sim.now
    latest: Vec3 | None = None  # the thesis's latest fix (level frame)
    aim = waypoint  # where the vehicle is asked to be (estimate frame)
    end = t0 + 12.0  # to arrive

    def opened(now: float) -> tuple[float, float, float]:
        """The mission's window, arrived at ``now`` (s): arrival, the grab, the end."""
        return now, now + hold_s, now + hold_s + grab_window_s

    while sim.now < end:
        sim.run_until(sim.now + 0.005)
        clock = sim.now + VEHICLE_CLOCK_OFFSET_S
        # the object taken hangs on the magnet; let go, it falls back onto its surface where
        # it was carried to, and moves on from there
        own = motion.at(sim.now - t0)
        if taken_at_m is None:
            obj = (own[0] + dropped_m[0], own[1] + dropped_m[1], own[2])
        else:
            obj = _magnet_ned(sim, quad)
        estimate = quad.estimate_m
        if sim.now >= next_position:  # LOCAL_POSITION_NED, to the arm and the steering
            next_position += 1.0 / position_hz
            if compensate:
                sim.send(VehiclePosition(clock, estimate, quad.velocity_m_s))
            if steering is not None:
                steering.on_position(sim.now, estimate, quad.velocity_m_s)
        if sim.now >= next_frame:
            next_frame += 1.0 / vision_hz
            rel = _relative_level(quad, obj)
            if math.hypot(rel[0], rel[1]) <= vision.view_m:
                sightings += 1
                # the node turns what the camera sees into LOCAL_NED with the vehicle's
                # estimate; the thesis takes it relative, as the arm frame
                seen_ned = tuple(
                    e + o - p for e, o, p in zip(estimate, obj, quad.position_m, strict=True)
                )
                in_ned = compensate and cond.vision_frame == "local_ned"
                vision.observe_point(sim.now, seen_ned if in_ned else rel)  # type: ignore[arg-type]
        for stamp, fix in vision.due(sim.now):
            in_ned = compensate and cond.vision_frame == "local_ned"
            if compensate:
                frame = TargetFrame.LOCAL_NED if in_ned else TargetFrame.LEVEL
                sim.send(TargetUpdate(VISION, frame, fix, stamp + VEHICLE_CLOCK_OFFSET_S))
            if steering is not None and in_ned:
                steering.on_fix(stamp, fix)
            elif steering is not None:
                steering.on_relative_fix(stamp, _level_to_ned(quad, fix))
            latest = fix
        if steering is not None and sim.now >= next_setpoint:  # SET_POSITION_TARGET_LOCAL_NED
            next_setpoint += 1.0 / setpoint_hz
            # while the arm reports the magnet holding (on, or on until demagnetised)
            steering.bound_descent(
                sim.core.magnet_state in (MagnetState.ON, MagnetState.DEMAGNETISING)
            )
            target = steering.setpoint(sim.now)
            fresh = steering.fix_age_s(sim.now) <= LOST_S
            if fresh:
                search = None
            # the last target held until the vehicle is there and still sees nothing
            if target is not None and (
                fresh or (search is None and quad.distance_to(target[0]) > SEARCH_NEAR_M)
            ):
                aim = target[0]
                quad.steer_to(*target)
            elif (began := near if near is not None else arrived) is not None and (
                sim.now >= began + search_after_s
            ):
                # not seen near the waypoint (or lost at the last target): search about it
                # until a fix; the mission's window runs from there when the hold had not yet
                # closed in
                datum = steering.last_target_m or waypoint
                search = search or Spiral(datum, track_spacing(vision.view_m))
                quad.steer_to(*search.setpoint(sim.now, estimate))
                if arrived is None:
                    arrived, grab_at, end = opened(sim.now)
        if near is None and quad.distance_to(waypoint) <= SEARCH_NEAR_M:
            near = sim.now
        if arrived is None and quad.distance_to(aim) < ARRIVED_M:
            arrived, grab_at, end = opened(sim.now)
        if arrived is not None and not math.isfinite(hover_error) and sim.now >= arrived + hold_s:
            want = [o - d for o, d in zip(obj, offset, strict=True)]
            hover_error = math.hypot(quad.position_m[0] - want[0], quad.position_m[1] - want[1])
        if arrived is not None and not compensate and not moved and latest is not None:
            # the thesis: the latest fix at arrival, solved once for level flight (arm frame)
            sim.send(MoveRequest(1, GCS, TargetFrame.BODY_FRD, latest, hold=False))
            moved = True
        if observe is not None and grab_sent:
            observe(sim, quad, obj)
            continue
        held = taken_at_m is not None
        taken_at_m = taken(
            sim.board.epm,
            taken_at_m,
            partial(magnet_to_object_m, sim, quad, obj),
            capture_radius_m,
        )
        if held and taken_at_m is None:
            dropped_m = (obj[0] - own[0], obj[1] - own[1])
        # ArduPilot's capture script grabs only while the arm intercepts the object (without a
        # track a grab is a plain magnet command) and says it is steadily on it (ON_TARGET);
        # PX4's mission sends its DO_GRIPPER as it is
        if (
            not grab_sent
            and sim.now >= grab_at
            and not (
                script_waits
                and not (
                    sim.core.arm_state is ArmState.HOLDING and sim.core.steadily_on_target(sim.now)
                )
            )
        ):
            grab_sent = True
            if observe is not None:
                continue  # the moment it would be asked: none is sent
            seen = len(sim.outputs)  # an answer can come at once (a refusal)
            sim.send(MagnetRequest(grab_id, GCS, MagnetAction.GRAB))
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
                distance = magnet_to_object_m(sim, quad, obj) if taken_at_m is None else taken_at_m
                return CaptureFigures(
                    taken_at_m is not None,
                    sim.now - arrived,
                    distance,
                    attempts,
                    missed,
                    _restarts(sim),
                    hover_error,
                    sightings,
                )
            elif ended is not None:
                # FAILED (or REFUSED): no goal on the object in its wait, or the magnet, on, never
                # on it (MISSED, the magnet on holding nothing): the capture script asks again
                # while the mission holds (after a MISSED the arm holds the magnet, still on, on
                # the object again and judges it anew)
                grab_id += 1
                grab_sent = False
                grab_at = sim.now
                missed += ended.refusal is Refusal.MISSED
                if ended.state is RequestState.REFUSED and ended.refusal is Refusal.MISSED:
                    # on from a miss with no target tracked to judge another against: the
                    # script releases it first (else it would ask again at every step)
                    sim.send(MagnetRequest(grab_id, GCS, MagnetAction.RELEASE))
                    grab_id += 1
                    grab_at = math.inf
                    releasing = True
        if releasing and sim.core.magnet_state is MagnetState.OFF:
            releasing = False
            grab_at = sim.now
    return CaptureFigures(
        False, math.inf, math.inf, attempts, missed, _restarts(sim), hover_error, sightings
    )


def taken(
    epm: Epm, taken_at_m: float | None, distance_m: Callable[[], float], radius_m: float
) -> float | None:
    """Whether the magnet holds the object now: how far (m) from it it took it, or None. An EPM
    that is ON takes the object the first moment it is within ``radius_m`` (``distance_m()``,
    m) and holds it until its demagnetising cycle ends; off or magnetising it holds nothing."""
    if not epm.holding:
        return None
    if taken_at_m is None and epm.state is MagnetReport.ON:
        near = distance_m()
        return near if near <= radius_m else None
    return taken_at_m


def magnet_to_object_m(sim: ClosedLoop, quad: Quadcopter, obj_ned_m: Vec3) -> float:
    """The magnet's true distance (m) from the object's point (NED, m) under ``quad``."""
    return math.dist(sim.magnet_in_level_frame(), _relative_level(quad, obj_ned_m))


def _magnet_ned(sim: ClosedLoop, quad: Quadcopter) -> Vec3:
    """Where the magnet truly is (NED, m): an object it has taken is there."""
    x, y, z = _level_to_ned(quad, sim.magnet_in_level_frame())
    p = quad.position_m
    return (p[0] + x, p[1] + y, p[2] + z)


def _level_to_ned(quad: Quadcopter, level_m: Vec3) -> Vec3:
    """A relative fix (level frame at the arm base) turned to NED by the heading."""
    c, s = math.cos(quad.yaw_rad), math.sin(quad.yaw_rad)
    x, y, z = level_m
    return (c * x - s * y, s * x + c * y, z)
