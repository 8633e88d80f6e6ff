"""Runs the MAVLink component on a real transport with a stand-in core (tests only).

    python -m tests.mavlink.harness --url udpin:127.0.0.1:0 [--key FILE [--required]]
        [--params FILE] [--latch-window S]

Prints ``READY <port>`` once listening. Stops on SIGTERM (or stdin closing), persisting the
signing timestamp. The loop: transport bytes -> MavlinkCodec -> MavlinkComponent -> core requests
to the stand-in core, whose outputs go back into the component; MAVLink outputs are encoded, sent.

The stand-in core, so a test can predict every answer:

=================  ===========================================================================
request            answer
=================  ===========================================================================
MoveRequest        REFUSED OUT_OF_REACH if |target| > 0.5 m; BUSY if a move or park runs;
                   else IN_PROGRESS at 0 %, +10 % per tick (20 ms), DONE after 10 ticks
ParkRequest        as a move (never out of reach)
StopRequest        ends a running move/park with FAILED "stopped"; DONE at once
MagnetRequest      BUSY if a magnet action runs; else IN_PROGRESS, DONE after 2 ticks
TargetUpdate       REFUSED (TargetRefused WORK_REGION) if z < 0; else its point becomes the
                   status goal (goal_joints_rad carries the target, for the test to see)
every request      a STATUSTEXT "core: <KIND> <request_id>" when it starts (to count runs)
=================  ===========================================================================
"""

from __future__ import annotations

import argparse
import math
import os
import select
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from payload_ctrl.app.upkeep import SIGNING_PERSIST_PERIOD_S
from payload_ctrl.core.events import (
    ArmState,
    MagnetAction,
    MagnetRequest,
    MagnetState,
    MoveRequest,
    ParkRequest,
    Refusal,
    RequestState,
    RequestUpdate,
    Severity,
    StatusText,
    StopRequest,
    TargetRefused,
    TargetUpdate,
    Tick,
    VehiclePosition,
)
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.mavlink.adapter import MavlinkCodec
from payload_ctrl.mavlink.component import MavlinkComponent
from payload_ctrl.mavlink.component_config import ComponentOutput, CoreRequest
from payload_ctrl.mavlink.decoders import DecodedEvent
from payload_ctrl.mavlink.messages import SysidChanged
from payload_ctrl.mavlink.signing import signing_from_key_file, store_timestamp
from payload_ctrl.mavlink.status import ArmStatusSnapshot, PayloadStatusFlags
from payload_ctrl.mavlink.transport import MavlinkTransport
from tests.mavlink.fake_params import FakeParams
from tests.settings import component_config

TICK_S = 0.02
MOVE_TICKS = 10
MAGNET_TICKS = 2
REACH_M = 0.5
HEARTBEAT_S = 0.25
"""Faster than the 1 Hz default, to keep the tests short (the rate is unit-tested)."""
MIRROR_HZ = 5.0

CoreOut = RequestUpdate | StatusText | TargetRefused


@dataclass
class _Job:
    request_id: int
    kind: str
    ticks: int
    done_after: int


class StandInCore:
    """The obvious core described in the module docstring."""

    def __init__(self) -> None:
        self.motion: _Job | None = None
        self.magnet_job: _Job | None = None
        self.magnet_target = MagnetState.OFF
        self.magnet = MagnetState.OFF
        self.goal = (math.nan, math.nan, math.nan)
        self.refusals = 0

    def handle(self, event: object) -> list[CoreOut]:
        if isinstance(event, MoveRequest | ParkRequest):
            kind = "MOVE" if isinstance(event, MoveRequest) else "PARK"
            if isinstance(event, MoveRequest) and math.dist((0, 0, 0), event.target) > REACH_M:
                self.refusals += 1
                return [
                    RequestUpdate(
                        event.request_id, RequestState.REFUSED, Refusal.OUT_OF_REACH, "out of reach"
                    )
                ]
            if self.motion is not None:
                return [RequestUpdate(event.request_id, RequestState.BUSY, Refusal.BUSY, "busy")]
            self.motion = _Job(event.request_id, kind, 0, MOVE_TICKS)
            return self._started(self.motion)
        if isinstance(event, StopRequest):
            out: list[CoreOut] = [StatusText(Severity.INFO, f"core: STOP {event.request_id}")]
            if self.motion is not None:
                out.append(
                    RequestUpdate(self.motion.request_id, RequestState.FAILED, text="stopped")
                )
                self.motion = None
            out.append(RequestUpdate(event.request_id, RequestState.DONE))
            return out
        if isinstance(event, MagnetRequest):
            if self.magnet_job is not None:
                return [RequestUpdate(event.request_id, RequestState.BUSY, Refusal.BUSY, "busy")]
            if event.action is MagnetAction.GRAB:
                self.magnet_target = MagnetState.ON
            elif event.action is MagnetAction.RELEASE:
                self.magnet_target = MagnetState.OFF
            self.magnet_job = _Job(event.request_id, "MAGNET", 0, MAGNET_TICKS)
            return self._started(self.magnet_job)
        if isinstance(event, TargetUpdate):
            if event.target[2] < 0.0:
                self.refusals += 1
                return [TargetRefused(Refusal.WORK_REGION, "above the arm")]
            self.goal = event.target
            return []
        return []

    @staticmethod
    def _started(job: _Job) -> list[CoreOut]:
        return [
            StatusText(Severity.INFO, f"core: {job.kind} {job.request_id}"),
            RequestUpdate(job.request_id, RequestState.IN_PROGRESS, progress_pct=0.0),
        ]

    def tick(self) -> list[CoreOut]:
        out: list[CoreOut] = []
        for attr in ("motion", "magnet_job"):
            job: _Job | None = getattr(self, attr)
            if job is None:
                continue
            job.ticks += 1
            if job.ticks >= job.done_after:
                setattr(self, attr, None)
                if attr == "magnet_job":
                    self.magnet = self.magnet_target
                out.append(RequestUpdate(job.request_id, RequestState.DONE))
            else:
                pct = 100.0 * job.ticks / job.done_after
                out.append(
                    RequestUpdate(job.request_id, RequestState.IN_PROGRESS, progress_pct=pct)
                )
        return out

    def snapshot(self) -> ArmStatusSnapshot:
        return ArmStatusSnapshot(
            arm_state=ArmState.MOVING if self.motion else ArmState.IDLE,
            joints_rad=(0.0, 0.5, -0.5),
            goal_joints_rad=self.goal,
            end_effector_m=(0.2, 0.0, 0.1),
            phi_c_rad=-0.3,
            magnet=self.magnet,
            flags=PayloadStatusFlags.BOARD_LINK_OK | PayloadStatusFlags.ATTITUDE_OK,
            refusal_count=self.refusals,
            board_age_s=0.01,
            attitude_age_s=math.inf,
        )


class Harness:
    """One loop owning all I/O: the MAVLink link, the component, the stand-in core."""

    def __init__(self, args: argparse.Namespace) -> None:
        key_path = Path(args.key) if args.key else None
        config = component_config(
            sysid=1,
            latch_window_s=args.latch_window,
            statustext_rate_hz=100.0,
            statustext_burst=50,
            in_progress_period_s=0.2,
            signing_required=key_path is not None and args.required,
            control_timeout_s=args.control_timeout,
            heartbeat_period_s=HEARTBEAT_S,
            mirror_rate_hz=MIRROR_HZ,
        )
        signing = None
        if key_path is not None:
            signing = signing_from_key_file(
                key_path, required=args.required, unix_time_s=time.time()
            )
        self.codec = MavlinkCodec(config.sysid, config.compid, signing)
        self.transport = MavlinkTransport(args.url)
        self.key_path = key_path
        self.next_persist_s = -math.inf
        self.component = MavlinkComponent(
            config, FakeParams(Path(args.params) if args.params else None)
        )
        self.core = StandInCore()
        self.running = True

    def route(self, now: float, outputs: list[ComponentOutput]) -> None:
        for out in outputs:
            if isinstance(out, SysidChanged):
                self.codec.sysid = out.sysid
            elif isinstance(out, CoreRequest | TargetUpdate):
                for answer in self.core.handle(out):
                    self.route(now, self.component.step(now, answer))
            elif isinstance(out, AttitudeSample | VehiclePosition):
                continue  # the stand-in core does not use vehicle data
            else:
                self.transport.send(self.codec.encode(out))

    def run(self) -> None:
        fd = self.transport.fileno()
        if fd is None:
            raise SystemExit("transport has no descriptor to wait on")
        next_tick = time.monotonic()
        print(f"READY {self.transport.local_port()}", flush=True)
        while self.running:
            timeout = max(0.0, next_tick - time.monotonic())
            readable, _, _ = select.select([fd, sys.stdin], [], [], timeout)
            now = time.monotonic()
            if sys.stdin in readable and not sys.stdin.readline():
                break
            if fd in readable:
                for event in self.receive():
                    self.route(now, self.component.step(now, event))
            if now >= next_tick:
                next_tick = now + TICK_S
                for answer in self.core.tick():
                    self.route(now, self.component.step(now, answer))
                self.route(now, self.component.step(now, self.core.snapshot()))
                self.route(now, self.component.step(now, Tick()))
            self.persist_signing(now)
        self.persist_signing(0.0, force=True)
        self.transport.close()

    def receive(self) -> list[DecodedEvent]:
        """Decode everything waiting (one datagram at a time for UDP)."""
        events: list[DecodedEvent] = []
        while data := self.transport.recv():
            events.extend(self.codec.decode(data, packet_boundary=self.transport.is_datagram))
        return events

    def persist_signing(self, now: float, *, force: bool = False) -> None:
        """Write the signing timestamp every ``SIGNING_PERSIST_PERIOD_S`` (or now, ``force``)."""
        if self.key_path is None or not (force or now >= self.next_persist_s):
            return
        store_timestamp(self.key_path, self.codec.signing_timestamp)
        self.next_persist_s = now + SIGNING_PERSIST_PERIOD_S


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--url", required=True)
    parser.add_argument("--key")
    parser.add_argument("--required", action="store_true")
    parser.add_argument("--params")
    parser.add_argument("--latch-window", type=float, default=0.3)
    parser.add_argument("--control-timeout", type=float, default=10.0)
    harness = Harness(parser.parse_args())

    def stop(_signum: int, _frame: object) -> None:
        harness.running = False

    signal.signal(signal.SIGTERM, stop)
    harness.run()
    os._exit(0)


if __name__ == "__main__":
    main()
