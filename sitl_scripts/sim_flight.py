"""A recorded flight of any length, made in simulated time by the project's own process.

An autopilot (HEARTBEAT 1 Hz, ATTITUDE at ``attitude_hz`` with a seeded sway and noise), a
ground station that takes control and then moves the arm between two level-frame points every
``move_period_s`` (a grab at one, a release at the other), and the emulated board
(``EmulatedBoardPort``): a ``PayloadProcess`` runs on them, recording to ``STEM.tlog`` and
``STEM.board`` as it does live. The inputs are made as the process goes: memory does not grow
with the flight's length. For the replay bench and its short seeded run in the tests.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.players import EmulatedBoardPort, MavlinkPlayer
from payload_ctrl.app.ports import BoardPort, Endpoints
from payload_ctrl.app.process import PayloadProcess
from payload_ctrl.app.replay_passes import STEP_S
from payload_ctrl.config import Config, default_config
from payload_ctrl.core.events import MagnetAction
from payload_ctrl.estimation.synthetic import Sway
from payload_ctrl.mavlink.ids import MAV_CMD_PAYLOAD_CONTROL, MAV_CMD_PAYLOAD_MOVE

START_UNIX_S = 1_700_000_000.0
POINTS = (
    (0.10, 0.0, 0.26, int(MagnetAction.GRAB)),
    (0.05, 0.08, 0.24, int(MagnetAction.RELEASE)),
)
"""The ground station's level-frame points (m) and the magnet action after arrival."""
FRAME_LEVEL = 20


def inputs(
    duration_s: float, attitude_hz: float, move_period_s: float, seed: int
) -> Iterator[tuple[float, bytes]]:
    """The autopilot's and the ground station's packets, by time (Unix s)."""
    rng = random.Random(seed)
    ap = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    sway = Sway(roll_amp_rad=math.radians(4.0), pitch_amp_rad=math.radians(2.0))
    period = 1.0 / attitude_hz
    next_heartbeat = 0.0
    next_move = 2.0
    moves = 0
    k = 0
    while (t := k * period) < duration_s:
        k += 1
        now = START_UNIX_S + t
        if t >= next_heartbeat:
            next_heartbeat += 1.0
            yield now, bytes(dialect.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3).pack(ap))
        if t >= next_move:
            next_move += move_period_s
            if moves == 0:
                cmd = dialect.MAVLink_command_long_message(
                    1, 50, MAV_CMD_PAYLOAD_CONTROL, 0, 1, 0, 0, 0, 0, 0, 0
                )
                yield now, bytes(cmd.pack(gcs))
            x, y, z, magnet = POINTS[moves % 2]
            moves += 1
            move = dialect.MAVLink_command_long_message(
                1, 50, MAV_CMD_PAYLOAD_MOVE, 0, FRAME_LEVEL, magnet, 0, 0, x, y, z
            )
            yield now + 0.001, bytes(move.pack(gcs))
        (roll, pitch, yaw), (rr, pr, yr) = sway.at(t)
        noise = 0.003
        att = dialect.MAVLink_attitude_message(
            int(t * 1000),
            roll + rng.gauss(0.0, noise),
            pitch + rng.gauss(0.0, noise),
            yaw,
            rr,
            pr,
            yr,
        )
        yield now, bytes(att.pack(ap))


def record_flight(
    stem: Path,
    duration_s: float,
    *,
    attitude_hz: float = 100.0,
    move_period_s: float = 20.0,
    seed: int = 1,
    config: Config | None = None,
    append: bool = False,
    start_s: float = START_UNIX_S,
    **run: object,
) -> Path:
    """Record a simulated flight of ``duration_s`` from ``start_s`` (Unix s) at ``stem``
    (.tlog, .board; after what is there with ``append``: a second run of the process); ``run``:
    ``run_recorded``'s keywords (a stepped wall clock, stalls, a kill). Returns stem."""
    if not append:
        for suffix in (".tlog", ".board"):
            stem.with_suffix(suffix).unlink(missing_ok=True)
    packets = (
        (start_s - START_UNIX_S + t, p)
        for t, p in inputs(duration_s, attitude_hz, move_period_s, seed)
    )
    mav = MavlinkPlayer(packets)
    return run_recorded(
        stem,
        mav,
        EmulatedBoardPort(),
        start_s,
        duration_s,
        config,
        **run,  # type: ignore[arg-type]
    )


def run_recorded(
    stem: Path,
    mav: MavlinkPlayer,
    board: BoardPort,
    start_s: float,
    duration_s: float,
    config: Config | None = None,
    step_s: float = STEP_S,
    *,
    wall: Callable[[float], float] | None = None,
    stalls: Sequence[tuple[float, float]] = (),
    killed: bool = False,
    late_s: float = 0.0,
    seed: int = 1,
) -> Path:
    """Run a process on players in simulated time from ``start_s`` for ``duration_s``, waking
    for each input and at least every ``step_s``, recording at ``stem``; returns stem.

    ``wall(now)``: the wall clock at ``now`` (default ``now``: a step of it is a step of this);
    ``stalls``: (s since the start, s) in which the loop does not run (a SIGSTOP, a starved
    process): what comes meanwhile waits for the first pass after; ``killed``: the run ends
    without a stop, as a SIGKILL right after the recording's last flush leaves it;
    ``late_s``: each pass wakes up to this much later than due (uniform, seeded by ``seed``),
    as a loop on a loaded computer does.
    """
    rng = random.Random(seed)
    clock = [start_s]
    wall_at = wall or (lambda now: now)
    process = PayloadProcess(
        config or default_config(),
        None,
        Endpoints("sim", "sim", stem),
        clock=lambda: clock[0],
        wall=lambda: wall_at(clock[0]),
        transport=mav,
        board=board,
    )
    now = start_s
    end = start_s + duration_s
    while now < end:
        mav.now = now
        process.step(now)
        now = max(min(mav.next_time, now + step_s), now + 1e-6) + rng.uniform(0.0, late_s)
        for at, length in stalls:
            if start_s + at <= now < start_s + at + length:
                now = start_s + at + length
        clock[0] = now
    if killed:
        assert process.recorder is not None
        process.recorder.flush()
        process.recorder = None  # its files close as they are: no stop is recorded
    else:
        process.close()
    return stem
