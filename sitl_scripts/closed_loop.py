"""The whole loop in simulated time: a swaying vehicle, the controller core and the emulated board.

Nothing here reads the clock: the vehicle's attitude (``Sway`` plus seeded noise) reaches the core
after a MAVLink delay, the core's commands are encoded with the board protocol and paced over the
emulated UART to the emulated firmware, which drives the AX-12A models; the board's status frames
come back the same way. The magnet's true position is the forward kinematics of the servos' true
horn positions, seen in the level frame through the true attitude, so a run measures how well the
arm keeps a point still while the vehicle sways, or meets a drifting target.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field
from typing import Protocol

from mcu_emulator.board import BoardModel
from payload_ctrl.app.wiring import controller_settings
from payload_ctrl.board.convert import command_frame, magnet_frame, report_event
from payload_ctrl.board.framing import BacaDecoder, encode
from payload_ctrl.board.protocol import REPORT_IDS, InfoRequest
from payload_ctrl.board.reports import InfoReport, RefusalReport, StatusReport
from payload_ctrl.config import default_config
from payload_ctrl.core.controller import Controller
from payload_ctrl.core.events import (
    BoardCommandOut,
    InputEvent,
    MagnetCommandOut,
    OutputEvent,
    Tick,
)
from payload_ctrl.core.settings import ControllerSettings
from payload_ctrl.estimation.angles import euler_rates_to_body_rates
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.estimation.synthetic import Sway
from payload_ctrl.kinematics import forward
from payload_ctrl.kinematics.frames import body_to_level, mat_vec
from payload_ctrl.vectors import Vec3


class Motion(Protocol):
    """The vehicle's true attitude: a ``Sway``, or a flight (``sitl_scripts.flight``)."""

    def at(self, t: float) -> tuple[Vec3, Vec3]:
        """True (roll, pitch, yaw) (rad) and Euler rates (rad/s) at ``t`` (s, non-decreasing)."""
        ...


VEHICLE_CLOCK_OFFSET_S = 1000.0
"""The vehicle booted this long before the companion's clock zero."""


@dataclass
class ClosedLoop:
    """One simulated system; ``run_until(t)`` advances it in steps of ``dt_s``.

    Parameters
    ----------
    sway:
        The vehicle's true motion.
    attitude_hz, mavlink_delay_s, noise_rad:
        The attitude stream: rate, transport delay and white noise on the angles.
    """

    settings: ControllerSettings = field(
        default_factory=lambda: controller_settings(default_config())
    )
    sway: Motion = field(default_factory=lambda: Sway(yaw_rate_rad_s=0.0, yaw0_rad=0.0))
    attitude_hz: float = 100.0
    mavlink_delay_s: float = 0.005
    noise_rad: float = 0.002
    seed: int = 7
    dt_s: float = 0.001
    now: float = 0.0
    core: Controller = field(init=False)
    board: BoardModel = field(init=False)
    outputs: list[tuple[float, OutputEvent]] = field(default_factory=list)
    status_s: float = field(default=-math.inf, init=False)
    """When the board's last STATUS reached the core (s): a grab is judged at one."""
    _decoder: BacaDecoder = field(init=False)
    _rng: random.Random = field(init=False)
    _inbox: list[tuple[float, InputEvent]] = field(default_factory=list)
    _next_attitude_s: float = 0.0
    _next_tick_s: float = 0.0
    _info_asked: bool = False

    def __post_init__(self) -> None:
        self.core = Controller(self.settings)
        self.board = BoardModel()
        self._decoder = BacaDecoder(REPORT_IDS)
        self._rng = random.Random(self.seed)

    # ------------------------------------------------------------------ truth

    def true_attitude(self, t: float) -> Vec3:
        """The vehicle's true roll, pitch, yaw (rad) at ``t``."""
        return self.sway.at(t)[0]

    def true_joints(self) -> Vec3:
        """The joint angles (rad) of the servos' true horn positions."""
        joints = self.settings.arm.joints
        q = [j.tick_to_angle(s.position) for j, s in zip(joints, self.board.servos, strict=True)]
        return (q[0], q[1], q[2])

    def magnet_in_level_frame(self) -> Vec3:
        """Where the magnet truly is (m), in the level frame at the arm base."""
        ee = forward(self.settings.arm, self.true_joints()).end_effector
        roll, pitch, _ = self.true_attitude(self.now)
        return body_to_level(mat_vec(self.settings.mount.rotation, ee), roll, pitch)

    # ------------------------------------------------------------------ driving

    def send(self, event: InputEvent) -> None:
        """Deliver an event to the core now (a request from a ground station, say)."""
        self._deliver(self.now, event)

    def run_until(self, t_end: float) -> None:
        """Advance the simulation to ``t_end`` (s)."""
        while self.now < t_end:
            self.now = round(self.now + self.dt_s, 9)
            now = self.now
            if now >= self._next_attitude_s:
                self._next_attitude_s += 1.0 / self.attitude_hz
                (roll, pitch, yaw), (dr, dp, dy) = self.sway.at(now)
                n = self._rng.gauss
                p, q, r = euler_rates_to_body_rates(roll, pitch, dr, dp, dy)
                sample = AttitudeSample(
                    now + VEHICLE_CLOCK_OFFSET_S,
                    roll + n(0.0, self.noise_rad),
                    pitch + n(0.0, self.noise_rad),
                    yaw,
                    p,
                    q,
                    r,
                )
                self._inbox.append((now + self.mavlink_delay_s, sample))
            due = [e for e in self._inbox if e[0] <= now]
            if due:
                self._inbox = [e for e in self._inbox if e[0] > now]
                for _, event in due:
                    self._deliver(now, event)
            data = self.board.step(now)
            if data:
                for item in self._decoder.feed(data):
                    if isinstance(item, StatusReport | RefusalReport | InfoReport):
                        self._deliver(now, report_event(item, self.settings.arm))
                    if isinstance(item, StatusReport):
                        self.status_s = now
                    if isinstance(item, StatusReport) and not self._info_asked:
                        self._info_asked = True  # as the board link does: what does it drive?
                        self.board.receive(encode(InfoRequest()), now)
            if now >= self._next_tick_s:
                self._next_tick_s = now + 0.005
                self._deliver(now, Tick())

    def _deliver(self, now: float, event: InputEvent) -> None:
        for out in self.core.step(now, event):
            self.outputs.append((now, out))
            if isinstance(out, BoardCommandOut):
                self.board.receive(encode(command_frame(out, self.settings.arm)), now)
            elif isinstance(out, MagnetCommandOut):
                self.board.receive(encode(magnet_frame(out)), now)
