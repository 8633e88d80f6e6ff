"""Driving the controller core with events, as the adapters would."""

import math
from dataclasses import dataclass, field, replace

from payload_ctrl.core.controller import Controller
from payload_ctrl.core.events import (
    NO_SEQ,
    BoardCommandOut,
    BoardFlags,
    BoardIdentity,
    BoardStatus,
    InputEvent,
    MagnetCommandOut,
    MagnetState,
    OutputEvent,
    Requester,
    RequestState,
    RequestUpdate,
    StatusText,
    Tick,
)
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.kinematics import default_arm
from tests.settings import controller_settings

GCS = Requester(255, 190)
TAKEN = -1
"""``status(seq=TAKEN)``: the board took every command that went out (as a healthy board does)."""
PARK = default_arm().park_rad
HEALTHY_INFO = BoardIdentity((1, 1, 0), 0x8A4210E0, (1, 2, 3), (12, 12, 12))
"""The INFO of a board driving the default arm's servos (ids 1, 2, 3, AX-12As)."""


def status(
    q=PARK,
    moving=(False, False, False),
    magnet=MagnetState.OFF,
    seq=TAKEN,
    boot=1,
    errors=(0, 0, 0),
) -> BoardStatus:
    """A board STATUS; ``seq`` TAKEN (the default): the last command ``Run`` saw go out."""
    return BoardStatus(q, moving, magnet, errors, seq, boot, BoardFlags.NONE)


@dataclass
class Run:
    """A controller plus a clock and a log of every output."""

    ctl: Controller = field(default_factory=lambda: Controller(controller_settings()))
    now: float = 100.0
    outputs: list[tuple[float, OutputEvent]] = field(default_factory=list)
    board: BoardStatus | None = None
    """The board's last status, repeated at 20 Hz as the board does; None: the board is silent."""
    board_sent_at: float = -1e9

    taken: bool = True
    """Whether the fake board's STATUS says it took each command (``last_seq``)."""

    def last_seq_out(self) -> int:
        """The seq of the last command that went out (NO_SEQ before the first)."""
        for _, o in reversed(self.outputs):
            if isinstance(o, BoardCommandOut | MagnetCommandOut):
                return o.seq
        return NO_SEQ

    def _as_board_sends(self, status_: BoardStatus) -> BoardStatus:
        if status_.last_seq == TAKEN:
            return replace(status_, last_seq=self.last_seq_out() if self.taken else NO_SEQ)
        return status_

    def send(self, event: InputEvent, dt: float = 0.0) -> list[OutputEvent]:
        self.now += dt
        if isinstance(event, BoardStatus):
            self.board, self.board_sent_at = event, self.now
            event = self._as_board_sends(event)
        elif self.board is not None and self.now - self.board_sent_at >= 0.05:
            self.board_sent_at = self.now
            repeated = self._as_board_sends(self.board)
            self.outputs.extend((self.now, o) for o in self.ctl.step(self.now, repeated))
        out = self.ctl.step(self.now, event)
        self.outputs.extend((self.now, o) for o in out)
        return out

    def silence_board(self) -> None:
        self.board = None

    def tick(self, dt: float = 0.01) -> list[OutputEvent]:
        return self.send(Tick(), dt)

    def attitude(self, roll=0.0, pitch=0.0, yaw=0.0, dt=0.01) -> list[OutputEvent]:
        return self.send(AttitudeSample(self.now + dt - 90.0, roll, pitch, yaw), dt)

    def commands(self) -> list[BoardCommandOut]:
        return [o for _, o in self.outputs if isinstance(o, BoardCommandOut)]

    def magnet_commands(self) -> list[MagnetCommandOut]:
        return [o for _, o in self.outputs if isinstance(o, MagnetCommandOut)]

    def updates(self, request_id: int) -> list[RequestUpdate]:
        return [
            o
            for _, o in self.outputs
            if isinstance(o, RequestUpdate) and o.request_id == request_id
        ]

    def last_state(self, request_id: int) -> RequestState:
        return self.updates(request_id)[-1].state

    def texts(self) -> list[str]:
        return [o.text for _, o in self.outputs if isinstance(o, StatusText)]

    def booted(self, first: BoardStatus | None = None) -> "Run":
        """The board's first STATUS (``first``, default the parked board), then its INFO
        confirming the arm's servos."""
        self.send(status() if first is None else first)
        self.send(HEALTHY_INFO)
        return self

    def level_flight(self, seconds: float = 0.3) -> None:
        for _ in range(round(seconds / 0.01)):
            self.attitude()


def angle_close(a, b, tol=1e-6) -> bool:
    return all(abs(math.remainder(x - y, 2 * math.pi)) < tol for x, y in zip(a, b, strict=True))


def scenario_outputs() -> list[tuple[float, OutputEvent]]:
    """A fixed scenario: a level-frame grab with hold, then 1 s of sway."""
    from payload_ctrl.core.events import MagnetAction, MoveRequest, TargetFrame

    run = Run().booted()
    run.level_flight()
    run.send(MoveRequest(1, GCS, TargetFrame.LEVEL, (0.08, 0.02, 0.24), MagnetAction.GRAB, True))
    run.tick()
    cmd = run.commands()[-1]
    run.send(status(cmd.joints_rad), 1.0)
    for k in range(100):
        run.attitude(roll=math.radians(6 * math.sin(k / 7)), pitch=0.02)
    return run.outputs


def scenario_digest() -> str:
    """SHA-256 of the scenario's outputs, with every float written exactly (repr)."""
    import hashlib

    return hashlib.sha256(repr(scenario_outputs()).encode()).hexdigest()
