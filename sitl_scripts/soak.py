"""A long simulated flight in accelerated time: the whole process, repeated captures, random faults.

Everything runs in this process on one simulated clock: the unchanged ``PayloadProcess`` (its
recorder, MAVLink codec and component, core and the real ``BoardLink``) talks to the emulated board
(``mcu_emulator.board.BoardModel``, paced as on the wire) through a simulated serial port, and to a
swaying vehicle and a scripted ground station through a simulated datagram link. Seeded faults
strike at random moments: corrupt UART bursts, brown-outs, a silent servo, the board unplugged, an
attitude dropout, a lossy ground link. The verdict is taken from the board's truth (the servo
horns and the magnet), never from what the controller says:

- region: every sampled pose of the true horns lies inside the work region;
- motion without a request: the horns move only while a request runs (from its COMMAND_LONG to
  its final ACK, or a hold until its STOP is answered, each plus a settling time) or while the
  firmware parks after a reset;
- magnet changes without a request: the magnet changes only while a grab or release runs;
- recording: every MAVLink packet in and out is in the .tlog, every byte over the UART in the
  .board file.

``python -m sitl_scripts.soak --duration 3600`` prints the figures (bench/soak_flight.py runs it).
"""

from __future__ import annotations

import argparse
import math
import random
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mavlink_defs.generated import payload_ctrl as dialect
from mcu_emulator.board import BoardModel
from mcu_emulator.faults import LineFaults
from mcu_emulator.firmware import FirmwareConfig
from payload_ctrl.app.ports import Endpoints
from payload_ctrl.app.process import PayloadProcess
from payload_ctrl.app.recording import FROM_BOARD, TO_BOARD, read_board_log, read_tlog
from payload_ctrl.app.wiring import board_link
from payload_ctrl.config import Config, load_config_text
from payload_ctrl.core.events import MagnetAction
from payload_ctrl.estimation.synthetic import Sway
from payload_ctrl.kinematics import default_arm, default_region, forward

EPOCH = 1_800_000_000.0
"""Unix time of the simulation's zero (the recording's time stamps)."""
STEP_S = 0.004
"""Simulated loop period (s)."""
SETTLE_S = 3.0
"""After a request ends, the horns may still close the last fraction of a degree (s)."""
BOOT_PARK_S = 10.0
"""After a reset the firmware parks on its own for at most this long (s)."""
MOTION_TICKS = 1.5
"""Horn travel within a sample window (ticks) that counts as motion."""
SAMPLE_S = 0.02

MOVE, HOLD, PARK, STOP, CONTROL = 47100, 47101, 47102, 47103, 47104
GRAB, RELEASE, KEEP = MagnetAction.GRAB, MagnetAction.RELEASE, MagnetAction.KEEP
BODY, LEVEL = 12, 20
IN_PROGRESS = 5


class SimSerial:
    """The pyserial calls ``BoardLink`` makes, onto a ``BoardModel`` in simulated time."""

    def __init__(self, soak: Soak) -> None:
        self._soak = soak
        self._rx = bytearray()

    @property
    def in_waiting(self) -> int:
        self._check()
        self._rx += self._soak.board.advance(self._soak.now)
        return len(self._rx)

    def read(self, n: int = 1) -> bytes:
        self._check()
        data, self._rx = bytes(self._rx[:n]), self._rx[n:]
        self._soak.uart_read += len(data)
        return data

    def write(self, data: bytes) -> int:
        self._check()
        self._soak.board.receive(bytes(data), self._soak.now)
        self._soak.uart_written += len(data)
        return len(data)

    def reset_input_buffer(self) -> None:
        self._rx.clear()

    def close(self) -> None:
        """Nothing to release."""

    def fileno(self) -> int:
        raise OSError("a simulated port has no descriptor")

    def _check(self) -> None:
        if self._soak.unplugged:
            raise OSError("device unplugged")


@dataclass
class SimDatagrams:
    """The process's MAVLink port: datagrams from the vehicle and the ground station."""

    soak: Soak
    inbox: list[tuple[float, bytes]] = field(default_factory=list)
    is_datagram: bool = True
    received: int = 0
    sent: int = 0

    def fileno(self) -> int | None:
        return None

    def recv(self) -> bytes:
        if self.inbox and self.inbox[0][0] <= self.soak.now:
            self.received += 1
            return self.inbox.pop(0)[1]
        return b""

    def send(self, packet: bytes) -> None:
        self.sent += 1
        self.soak.to_ground(packet)

    def close(self) -> None:
        """Nothing to close."""


@dataclass
class Request:
    """One command of the ground station's script, with the window in which it may move."""

    command: int
    params: tuple[float, ...]
    sent_s: float = math.nan
    tries: int = 0
    result: int | None = None
    answered_s: float = math.nan
    last_try_s: float = math.nan
    heard: bool = False
    """An IN_PROGRESS came: it runs, no retry (as MAVSDK and QGroundControl do)."""
    delay_s: float = 0.5
    """The operator's pause before sending it (s)."""
    queued_s: float = math.nan


@dataclass
class FlightSoakVerdict:
    """What the flight showed; ``ok`` when every count that must be zero is."""

    simulated_s: float
    wall_s: float
    captures: int
    requests: int
    results: dict[int, int]
    faults: dict[str, int]
    region_violations: int
    motions_without_request: int
    magnet_changes_without_request: int
    magnet_changes: int
    tlog_missing: int
    board_bytes_missing: int
    unanswered: int
    internal_errors: int

    @property
    def ok(self) -> bool:
        return not (
            self.region_violations
            or self.motions_without_request
            or self.magnet_changes_without_request
            or self.tlog_missing
            or self.board_bytes_missing
            or self.unanswered
            or self.internal_errors
        )


class Soak:
    """One simulated flight; ``run()`` returns its verdict.

    Parameters
    ----------
    duration_s:
        Simulated flight time (s).
    seed:
        Seeds the faults, the targets and the link losses.
    folder:
        Where the recording goes.
    """

    def __init__(self, duration_s: float, seed: int, folder: Path) -> None:
        self.duration_s = duration_s
        self.rng = random.Random(seed)
        self.now = 0.0
        self.unplugged = False
        self.uart_written = 0
        self.uart_read = 0
        self.arm = default_arm()
        self.region = default_region()
        config: Config = load_config_text("[log]\nflush_interval_s = 1.0\n")
        self.board = BoardModel(
            config=FirmwareConfig.for_arm(), start_ticks=FirmwareConfig.for_arm().park_ticks
        )
        self.mav = SimDatagrams(self)
        self.link = board_link(config, "sim://board", self._open_port)
        self.stem = folder / "soak"
        self.process = PayloadProcess(
            config,
            None,
            Endpoints("sim", "sim://board", self.stem),
            clock=lambda: self.now,
            wall=lambda: EPOCH + self.now,
            transport=self.mav,
            board=self.link,
        )
        self.vehicle_mav = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
        self.gcs_mav = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
        self.gcs_parser = dialect.MAVLink(None)
        self.gcs_parser.robust_parsing = True
        self.sway = Sway(roll_amp_rad=math.radians(4.0), pitch_amp_rad=math.radians(2.0))
        self.attitude_off_until = -1.0
        self.ground_loss = 0.0
        self.ground_loss_until = -1.0
        self.script: list[Request] = []
        self.current: Request | None = None
        self.done: list[Request] = []
        self.windows: list[tuple[float, float, bool]] = []
        """(start, end, magnet) of every span the arm may move (magnet: it may change too)."""
        self.faults: dict[str, int] = {}
        self.captures = 0
        self._next_fault_s = 20.0
        self._fault_end: list[tuple[float, Callable[[], None]]] = []
        self._next = {"hb": 0.0, "att": 0.0, "pos": 0.0, "gcs_hb": 0.0, "sample": 0.0}
        self._truth: list[tuple[float, tuple[float, float, float], bool]] = []
        self._in_control = False
        self._hold_from: float | None = None
        """When the running hold's HOLD was sent (it may move until its STOP is answered)."""

    # ------------------------------------------------------------------ the links

    def _open_port(self, url: str, **_: Any) -> SimSerial:
        if self.unplugged:
            raise OSError(f"{url}: no such device")
        return SimSerial(self)

    def to_ground(self, packet: bytes) -> None:
        """A packet the process sent: the ground station reads its answers."""
        for msg in self.gcs_parser.parse_buffer(packet) or []:
            kind = msg.get_type()
            if kind == "COMMAND_LONG" and (msg.target_system, msg.target_component) == (1, 1):
                # the autopilot takes the stream requests
                ack = self.vehicle_mav.command_ack_encode(msg.command, 0, 0, 0, 1, 50)
                self._deliver(ack.pack(self.vehicle_mav))
                continue
            if kind != "COMMAND_ACK" or msg.target_system != 255:
                continue
            req = self.current
            if req is None or msg.command != req.command:
                continue
            if msg.result == IN_PROGRESS:
                req.heard = True
                continue
            req.result, req.answered_s = msg.result, self.now

    def _deliver(self, packet: bytes, delay_s: float = 0.001) -> None:
        self.mav.inbox.append((self.now + delay_s, packet))

    # ------------------------------------------------------------------ the vehicle

    def _vehicle(self) -> None:
        t = self.now
        nxt = self._next
        if t >= nxt["hb"]:
            nxt["hb"] = t + 1.0
            self._deliver(
                self.vehicle_mav.heartbeat_encode(2, 3, 81, 4, 4, 3).pack(self.vehicle_mav)
            )
        if t >= nxt["att"]:
            nxt["att"] = t + 0.02
            if t >= self.attitude_off_until:
                (roll, pitch, yaw), (dr, dp, dy) = self.sway.at(t)
                msg = self.vehicle_mav.attitude_encode(
                    int(t * 1000) + 5000, roll, pitch, yaw, dr, dp, dy
                )
                self._deliver(msg.pack(self.vehicle_mav))
        if t >= nxt["pos"]:
            nxt["pos"] = t + 0.1
            msg = self.vehicle_mav.local_position_ned_encode(
                int(t * 1000) + 5000, 0.0, 0.0, -1.5, 0.0, 0.0, 0.0
            )
            self._deliver(msg.pack(self.vehicle_mav))

    # ------------------------------------------------------------------ the ground station

    def _ground(self) -> None:
        t = self.now
        if t >= self._next["gcs_hb"]:
            self._next["gcs_hb"] = t + 1.0
            self._ground_send(self.gcs_mav.heartbeat_encode(6, 8, 0, 0, 4, 3).pack(self.gcs_mav))
        req = self.current
        if req is None:
            if not self.script:
                self._plan_capture()
            self.current = req = self.script.pop(0)
            req.queued_s = t
        if math.isnan(req.sent_s) and t - req.queued_s < req.delay_s:
            return
        if req.result is not None:
            self._close(req)
            return
        if not math.isnan(req.sent_s) and t - req.sent_s > 40.0:
            req.result, req.answered_s = -1, t  # never answered
            self._close(req)
            return
        if math.isnan(req.sent_s) or (not req.heard and t - req.last_try_s > 1.5 and req.tries < 4):
            if math.isnan(req.sent_s):
                req.sent_s = t
            p = list(req.params) + [0.0] * (7 - len(req.params))
            cmd = self.gcs_mav.command_long_encode(1, 50, req.command, req.tries, *p)
            self._ground_send(cmd.pack(self.gcs_mav))
            req.tries += 1
            req.last_try_s = t

    def _ground_send(self, packet: bytes) -> None:
        if self.now < self.ground_loss_until and self.rng.random() < self.ground_loss:
            return
        self._deliver(packet, 0.003)

    def _close(self, req: Request) -> None:
        self.done.append(req)
        self.current = None
        magnet = req.command == MOVE and req.params[1] in (GRAB, RELEASE)
        if req.command == HOLD and req.result == 0:
            # the hold runs on until its STOP is answered: the next request (the STOP) closes it
            self._hold_from = req.sent_s
            return
        start = self._hold_from if req.command == STOP else None
        if start is not None:
            self._hold_from = None
        self.windows.append(
            (req.sent_s if start is None else start, req.answered_s + SETTLE_S, magnet)
        )
        if req.command == MOVE and req.params[1] == RELEASE and req.result == 0:
            self.captures += 1

    def _plan_capture(self) -> None:
        r = self.rng
        x, y = r.uniform(0.03, 0.09), r.uniform(-0.05, 0.05)
        steps: list[Request] = []
        if not self._in_control:
            steps.append(Request(CONTROL, (1.0,)))
            self._in_control = True
        steps += [
            Request(MOVE, (BODY, KEEP, 0, 0, x, y, 0.22)),
            Request(MOVE, (BODY, GRAB, 0, 0, x, y, 0.25)),
            Request(HOLD, (LEVEL, KEEP, 0, 0, x, y, 0.24)),
            Request(STOP, (), delay_s=r.uniform(2.0, 8.0)),  # held against the sway meanwhile
            Request(PARK, ()),
            Request(MOVE, (BODY, RELEASE, 0, 0, 0.05, 0.0, 0.25)),
            Request(PARK, ()),
        ]
        self.script += steps

    # ------------------------------------------------------------------ faults

    def _faults(self) -> None:
        t = self.now
        for _, undo in [f for f in self._fault_end if f[0] <= t]:
            undo()
        self._fault_end = [f for f in self._fault_end if f[0] > t]
        if t < self._next_fault_s:
            return
        self._next_fault_s = t + self.rng.uniform(30.0, 90.0)
        kind = self.rng.choice(
            ["corrupt", "brownout", "silent_servo", "unplug", "attitude", "ground_loss"]
        )
        self.faults[kind] = self.faults.get(kind, 0) + 1
        board = self.board
        if kind == "corrupt":
            board.tx_faults = LineFaults(corrupt_rate=0.01, seed=self.rng.randrange(1 << 30))
            board.rx_faults = LineFaults(corrupt_rate=0.01, seed=self.rng.randrange(1 << 30))

            def clean() -> None:
                board.tx_faults, board.rx_faults = LineFaults(), LineFaults()

            self._fault_end.append((t + 5.0, clean))
        elif kind == "brownout":
            board.brownout(t)
            self.windows.append((t, t + BOOT_PARK_S, False))
        elif kind == "silent_servo":
            servo = board.servos[self.rng.randrange(3)]
            servo.silent = True
            self._fault_end.append((t + 1.0, lambda: setattr(servo, "silent", False)))
        elif kind == "unplug":
            self.unplugged = True
            self._fault_end.append((t + 1.0, lambda: setattr(self, "unplugged", False)))
        elif kind == "attitude":
            self.attitude_off_until = t + 2.0
        else:
            self.ground_loss, self.ground_loss_until = 0.1, t + 5.0

    # ------------------------------------------------------------------ truth

    def _sample(self) -> None:
        if self.now < self._next["sample"]:
            return
        self._next["sample"] = self.now + SAMPLE_S
        s = self.board.servos
        self.board.epm.step(self.now)
        self._truth.append(
            (self.now, (s[0].position, s[1].position, s[2].position), self.board.epm.holding)
        )

    def _allowed(self, t: float, magnet: bool) -> bool:
        running = self.current is not None and not math.isnan(self.current.sent_s)
        if running and self.current is not None:
            cur = self.current
            if t >= cur.sent_s and (not magnet or (cur.command == MOVE and cur.params[1])):
                return True
        hold = self._hold_from
        if hold is not None and t >= hold and not magnet:
            return True
        return any(a <= t <= b and (m or not magnet) for a, b, m in self.windows)

    # ------------------------------------------------------------------ the run

    def run(self) -> FlightSoakVerdict:
        wall0 = time.perf_counter()
        region_bad = motions = magnet_bad = magnet_changes = 0
        last: tuple[float, tuple[float, float, float], bool] | None = None
        moving_episode = False
        while self.now < self.duration_s:
            self.now = round(self.now + STEP_S, 6)
            self._faults()
            self._vehicle()
            self._ground()
            self.process.step(self.now)
            self._sample()
            sample = self._truth[-1] if self._truth else None
            if sample is None or sample is last:
                continue
            t, ticks, holding = sample
            q = tuple(j.tick_to_angle(k) for j, k in zip(self.arm.joints, ticks, strict=True))
            pose = forward(self.arm, q)  # type: ignore[arg-type]
            if self.region.pose_violation(pose.joint2, pose.joint3, pose.end_effector):
                region_bad += 1
            if last is not None:
                moved = max(abs(a - b) for a, b in zip(ticks, last[1], strict=True))
                if moved > MOTION_TICKS / 2 and not self._allowed(t, magnet=False):
                    if not moving_episode:
                        motions += 1
                    moving_episode = True
                else:
                    moving_episode = False
                if holding != last[2]:
                    magnet_changes += 1
                    if not self._allowed(t, magnet=True):
                        magnet_bad += 1
            last = sample
            if len(self._truth) > 10_000:
                del self._truth[:-2]
        self.process.close()
        wall = time.perf_counter() - wall0
        tlog = sum(1 for _ in read_tlog(self.stem.with_suffix(".tlog")))
        board_in = board_out = 0
        for rec in read_board_log(self.stem.with_suffix(".board")):
            if rec.direction == TO_BOARD:
                board_out += len(rec.data)
            elif rec.direction == FROM_BOARD:
                board_in += len(rec.data)
        results: dict[int, int] = {}
        for req in self.done:
            key = -1 if req.result is None else req.result
            results[key] = results.get(key, 0) + 1
        return FlightSoakVerdict(
            simulated_s=self.now,
            wall_s=wall,
            captures=self.captures,
            requests=len(self.done),
            results=results,
            faults=dict(self.faults),
            region_violations=region_bad,
            motions_without_request=motions,
            magnet_changes_without_request=magnet_bad,
            magnet_changes=magnet_changes,
            tlog_missing=(self.mav.received + self.mav.sent) - tlog,
            board_bytes_missing=(self.uart_written - board_out) + (self.uart_read - board_in),
            unanswered=results.get(-1, 0),
            internal_errors=self.process.internal_errors,
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        allow_abbrev=False, prog="python -m sitl_scripts.soak", description=__doc__
    )
    parser.add_argument("--duration", type=float, default=3600.0, help="simulated seconds")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        verdict = Soak(args.duration, args.seed, Path(folder)).run()
    print(verdict)
    return 0 if verdict.ok else 1


if __name__ == "__main__":
    sys.exit(main())
