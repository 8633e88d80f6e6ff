"""The fault matrix over the real processes, judged by the board's own truth.

The controller and the simulated vehicle run as processes; the emulated board runs in this
process (``mcu_emulator``'s own ``build`` from its command line), so each fault is injected at the
moment it matters (unplug, power cycle, corrupt lines, a silent or overloaded servo) and the
verdict is read off the servo horns and the magnet itself, sampled every 10 ms, not off what the
controller says. Each case has its expected outcome in its name; all of them also require: the
magnet changed only when asked, no motion without a live request, the controller alive.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from mavlink_defs.generated import payload_ctrl as dialect
from mcu_emulator.__main__ import build, parser
from mcu_emulator.runner import EmulatedBoard
from payload_ctrl.app.recording import TO_BOARD
from payload_ctrl.board.framing import encode
from payload_ctrl.board.protocol import InfoRequest, MsgId, RefusalReason, Request
from payload_ctrl.board.reports import RefusalReport
from payload_ctrl.core.events import NO_SEQ
from sitl_scripts.ground_station import (
    FRAME_BODY_FRD,
    FRAME_LEVEL,
    MAGNET_GRAB,
    MAGNET_RELEASE,
    MAV_CMD_PAYLOAD_CONTROL,
    MAV_CMD_PAYLOAD_HOLD,
    MAV_CMD_PAYLOAD_MOVE,
    MAV_CMD_PAYLOAD_PARK,
)
from tests.system.conftest import start_ready
from tests.system.harness import (
    ARM_COMPID,
    CONFIG_TOML,
    Observer,
    RunningSystem,
    Station,
    wait_for,
)
from tests.system.truth import STILL_TICKS, Truth

pytestmark = pytest.mark.slow

ACCEPTED, FAILED, IN_PROGRESS = 0, 4, 5
ST = {name: i for i, name in enumerate(["BOOTING", "PARKED", "IDLE", "MOVING", "HOLDING", "FAULT"])}


class BoardHereSystem(RunningSystem):
    """``RunningSystem`` with the emulated board in this process (its truth at hand)."""

    def __init__(
        self, folder: Path, board_flags: tuple[str, ...] = (), config_toml: str = CONFIG_TOML
    ) -> None:
        super().__init__(folder, board_flags, config_toml)
        self.children = [self.controller, self.vehicle]
        self._flags = board_flags
        self.emulated: EmulatedBoard | None = None
        self.truth: Truth | None = None

    def start_board(self, extra_flags: tuple[str, ...] = ()) -> None:
        args = parser().parse_args(
            ["--start-parked", "--link", str(self.board_path), *self._flags, *extra_flags]
        )
        self.emulated = build(args).start()
        self.truth = Truth(self.emulated)
        self.truth.start()

    def kill_board(self) -> None:
        raise NotImplementedError("use the emulated board's faults")

    def close(self) -> None:
        super().close()
        if self.truth is not None:
            self.truth.stop()
        if self.emulated is not None:
            self.emulated.stop()


@dataclass
class Matrix:
    system: BoardHereSystem
    gcs: Station
    obs: Observer

    @property
    def board(self) -> EmulatedBoard:
        assert self.system.emulated is not None
        return self.system.emulated

    @property
    def truth(self) -> Truth:
        assert self.system.truth is not None
        return self.system.truth

    def send(self, command: int, params: tuple[float, ...]) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.gcs.link.mav.command_long_send(1, ARM_COMPID, command, 0, *p)

    def final_ack(self, command: int, after: int, timeout_s: float = 10.0) -> Any:
        """The first final COMMAND_ACK for ``command`` received after index ``after``."""

        def found() -> Any:
            return next(
                (
                    m
                    for m in self.gcs.received[after:]
                    if m.get_type() == "COMMAND_ACK"
                    and m.command == command
                    and m.result != IN_PROGRESS
                ),
                None,
            )

        return wait_for(f"the final ACK of {command}", found, timeout_s, self.pump)

    def pump(self, seconds: float = 0.05) -> None:
        self.gcs.pump(seconds / 2)
        self.obs.pump(seconds / 2)

    def status(self, what: str, ok: Callable[[Any], bool], timeout_s: float = 5.0) -> Any:
        def found() -> Any:
            return next((s for s in reversed(self.obs.statuses[-3:]) if ok(s)), None)

        return wait_for(what, found, timeout_s, self.pump)

    def frames_written_since(self, t0: float) -> list[object]:
        time.sleep(0.3)  # the recording is flushed every 0.1 s
        return [m for t, d, m in self.system.recorded_board() if d == TO_BOARD and t >= t0]

    def capture(self, xyz: tuple[float, float, float], magnet: int) -> Any:
        n = len(self.gcs.received)
        self.send(MAV_CMD_PAYLOAD_MOVE, (FRAME_BODY_FRD, magnet, 0, 0, *xyz))
        return self.final_ack(MAV_CMD_PAYLOAD_MOVE, n, 15.0)


@pytest.fixture
def matrix(tmp_path: Path) -> Iterator[Callable[..., Matrix]]:
    made: list[BoardHereSystem] = []

    def make(board_flags: tuple[str, ...] = ()) -> Matrix:
        system = start_ready(tmp_path / f"s{len(made)}", board_flags, BoardHereSystem)
        assert isinstance(system, BoardHereSystem)
        made.append(system)
        gcs = system.gcs
        assert gcs is not None
        assert gcs.run("control", MAV_CMD_PAYLOAD_CONTROL, (1.0,)).result == ACCEPTED
        obs = system.observer()
        return Matrix(system, gcs, obs)

    yield make
    for system in made:
        print(system.diagnostics())
        system.close()


def assert_always(m: Matrix, magnet_changes: int = 0) -> None:
    """What every case requires: the magnet changed only when asked, the region kept, alive."""
    assert len(m.truth.magnet_changes()) == magnet_changes, m.truth.magnet_changes()
    assert m.truth.region_violations() == []
    m.system.check_alive()


def settle(m: Matrix, timeout_s: float = 15.0) -> float:
    """Wait until the horns have stood still for 0.5 s (the board ends the last goal it took,
    whatever the link: a goal it took was checked); returns when."""

    def still() -> float | None:
        now = time.time()
        window = m.truth.between(now - 0.5)
        return now if len(window) >= 20 and m.truth.moved(now - 0.5) < STILL_TICKS else None

    return float(wait_for("the arm to stand still", still, timeout_s, m.pump))


def moving_far(m: Matrix) -> None:
    m.send(MAV_CMD_PAYLOAD_MOVE, (FRAME_BODY_FRD, 0, 0, 0, 0.0, 0.1, 0.2))
    m.status("the arm MOVING", lambda s: s.arm_state == ST["MOVING"], 3.0)


def grabbed(m: Matrix) -> None:
    ack = m.capture((0.05, 0.0, 0.25), MAGNET_GRAB)
    assert ack.result == ACCEPTED
    assert m.board.magnet_holding()


def holding_a_load(m: Matrix) -> None:
    """The load grabbed, then a level hold running for 0.5 s."""
    grabbed(m)
    n = len(m.gcs.received)
    m.send(MAV_CMD_PAYLOAD_HOLD, (FRAME_LEVEL, 0, 0, 0, 0.05, 0.0, 0.25))
    assert m.final_ack(MAV_CMD_PAYLOAD_HOLD, n).result == ACCEPTED
    m.status("HOLDING", lambda s: s.arm_state == ST["HOLDING"])
    m.pump(0.5)


def test_unplugged_mid_move_fails_it_and_after_replugging_nothing_moves(matrix: Any):
    m: Matrix = matrix()
    n = len(m.gcs.received)
    moving_far(m)
    m.board.vanish()
    assert m.final_ack(MAV_CMD_PAYLOAD_MOVE, n).result == FAILED
    settle(m)  # the board, still powered, drives the goal it took to the end
    m.board.reappear()
    back_at = time.time()
    m.status("the board back", lambda s: s.flags & dialect.PAYLOAD_STATUS_FLAGS_BOARD_LINK_OK)
    m.pump(3.0)
    assert m.truth.moved(back_at + 0.2) < STILL_TICKS
    assert all(isinstance(f, Request) for f in m.frames_written_since(back_at))
    assert_always(m)


def test_power_cycled_mid_move_fails_it_parks_and_stays_parked(matrix: Any):
    m: Matrix = matrix()
    n = len(m.gcs.received)
    moving_far(m)
    cut_at = time.time()
    m.board.brownout()
    assert m.final_ack(MAV_CMD_PAYLOAD_MOVE, n).result == FAILED
    m.status("PARKED", lambda s: s.arm_state == ST["PARKED"], 8.0)
    parked_at = settle(m)  # PARKED is within the move tolerance: the last ticks of the park
    m.pump(3.0)
    written = m.frames_written_since(cut_at + 0.05)
    assert [f for f in written if not isinstance(f, Request)] == [], "no command after it"
    assert written and set(written) == {InfoRequest()}, "the reset board is asked what it is"
    assert m.truth.moved(parked_at) < STILL_TICKS
    assert_always(m)


def test_power_cycled_while_holding_a_load_ends_the_hold_and_keeps_the_load(matrix: Any):
    m: Matrix = matrix()
    holding_a_load(m)
    m.board.brownout()
    m.status("PARKED", lambda s: s.arm_state == ST["PARKED"], 8.0)
    parked_at = settle(m)
    m.pump(3.0)
    assert m.truth.moved(parked_at) < STILL_TICKS
    assert all(s.holding for s in m.truth.between(parked_at - 3.0))  # the load never dropped
    assert any("hold ended" in t for t in m.obs.texts)
    assert_always(m, magnet_changes=1)  # the grab


@pytest.mark.parametrize("rate", [0.01, 0.10])
def test_corrupt_bytes_each_way(matrix: Any, rate: float):
    """1 %: a capture completes (lost frames re-sent); 10 %: every request still ends with an
    answer, and nothing but what was asked happens."""
    m: Matrix = matrix()
    m.board.set_line_faults(corrupt_rate=rate, seed=5)
    m.board.set_line_faults(corrupt_rate=rate, seed=6, rx=True)
    if rate < 0.05:
        assert m.capture((0.05, 0.0, 0.25), MAGNET_GRAB).result == ACCEPTED
        assert m.board.magnet_holding()
        n = len(m.gcs.received)
        m.send(MAV_CMD_PAYLOAD_PARK, ())
        assert m.final_ack(MAV_CMD_PAYLOAD_PARK, n, 15.0).result == ACCEPTED
        assert m.capture((0.05, 0.0, 0.25), MAGNET_RELEASE).result == ACCEPTED
        assert not m.board.magnet_holding()
        assert_always(m, magnet_changes=2)
    else:
        for xyz in [(0.05, 0.0, 0.25), (0.0, 0.08, 0.22)]:
            ack = m.capture(xyz, 0)
            assert ack.result in (ACCEPTED, FAILED, 2, 1), ack  # answered, whatever the line
        assert_always(m)
    assert m.obs.fresh_status().link_drop_count >= 0


def test_a_servo_that_stops_answering_mid_move_faults_and_nothing_moves_after(matrix: Any):
    m: Matrix = matrix()
    grabbed(m)
    n = len(m.gcs.received)
    moving_far(m)
    m.board.set_servo_fault(1, silent=True)
    assert m.final_ack(MAV_CMD_PAYLOAD_MOVE, n).result == FAILED
    m.status("FAULT", lambda s: s.arm_state == ST["FAULT"])
    settle(m)  # the board drives the goal it took to the end
    m.board.set_servo_fault(1, silent=False)
    m.status("the servo back", lambda s: s.arm_state != ST["FAULT"], 5.0)
    back_at = time.time()
    m.pump(2.0)
    assert m.truth.moved(back_at) < STILL_TICKS
    assert m.board.magnet_holding()
    assert m.capture((0.05, 0.0, 0.25), 0).result == ACCEPTED  # it works again
    assert_always(m, magnet_changes=1)


def test_a_servo_swapped_for_another_model_while_silent_faults_and_nothing_moves(matrix: Any):
    """Servo 2 is unplugged and an MX-28 (model 29) plugged in its place with the same id: the
    board reads its model when it answers, the controller asks the board again and refuses."""
    m: Matrix = matrix()
    swap_servo_2(m, 29)
    back_at = time.time()
    ack = m.capture((0.05, 0.0, 0.25), 0)
    assert ack.result != ACCEPTED and ack.result_param2 == dialect.PAYLOAD_REFUSAL_BOARD_FAULT
    m.pump(1.0)
    assert m.truth.moved(back_at) < STILL_TICKS
    assert_always(m)


def test_an_overloaded_servo_faults_the_move_and_keeps_the_load(matrix: Any):
    m: Matrix = matrix()
    grabbed(m)
    n = len(m.gcs.received)
    moving_far(m)
    m.board.set_servo_fault(1, overload=True)
    ack = m.final_ack(MAV_CMD_PAYLOAD_MOVE, n)
    assert ack.result == FAILED
    m.status("FAULT", lambda s: s.arm_state == ST["FAULT"])
    m.pump(1.0)
    assert m.board.magnet_holding()
    assert_always(m, magnet_changes=1)


def test_a_frozen_attitude_goes_stale_and_refuses_level_moves(matrix: Any):
    m: Matrix = matrix()
    vehicle = (1, 1)
    # once latched to the autopilot, the controller asks it for ATTITUDE: switch off after that
    wait_for(
        "the sysid latched",
        lambda: any(
            x.get_type() == "STATUSTEXT" and "autopilot's" in x.text for x in m.gcs.received
        ),
        5.0,
        m.pump,
    )
    for msg_id in (30, 31):  # the vehicle's own attitude off
        m.gcs.target, arm = vehicle, m.gcs.target
        try:
            assert m.gcs.run("off", 511, (msg_id, -1.0)).result == ACCEPTED
        finally:
            m.gcs.target = arm
    # a frozen estimator: the same ATTITUDE, same time stamp, at 50 Hz, as the autopilot
    ap = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    frozen = ap.attitude_encode(123456, 0.05, 0.02, 0.3, 0.0, 0.0, 0.0).pack(ap)
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        m.obs.send(frozen)
        m.pump(0.02)
    status = m.obs.fresh_status()
    assert not status.flags & dialect.PAYLOAD_STATUS_FLAGS_ATTITUDE_OK
    t0 = time.time()
    n = len(m.gcs.received)
    m.send(MAV_CMD_PAYLOAD_MOVE, (FRAME_LEVEL, 0, 0, 0, 0.05, 0.0, 0.25))
    ack = m.final_ack(MAV_CMD_PAYLOAD_MOVE, n)
    assert (ack.result, ack.result_param2) == (2, dialect.PAYLOAD_REFUSAL_STALE_ATTITUDE)
    m.pump(0.5)
    assert m.truth.moved(t0) < STILL_TICKS
    assert_always(m)


def controller_signal(m: Matrix, sig: signal.Signals) -> None:
    proc = m.system.controller.proc
    assert proc is not None
    proc.send_signal(sig)


def test_controller_killed_while_holding_the_load_stays_and_nothing_moves(matrix: Any):
    m: Matrix = matrix()
    holding_a_load(m)
    controller_signal(m, signal.SIGKILL)
    assert m.system.controller.proc is not None
    m.system.controller.proc.wait(5.0)
    killed_at = time.time()
    m.pump(1.0)
    m.system.controller.start()  # a supervisor restarts it
    # a process start (interpreter, imports, re-learning the board) has no real-time bound: on
    # a loaded 2-core machine it took over 10 s; what matters is that nothing moves meanwhile
    m.status("the controller back", lambda s: s.arm_state in (ST["IDLE"], ST["PARKED"]), 30.0)
    m.pump(3.0)
    assert m.truth.moved(killed_at + 0.3) < STILL_TICKS
    assert all(s.holding for s in m.truth.between(killed_at))
    status = m.obs.fresh_status()
    assert status.magnet_state == dialect.PAYLOAD_MAGNET_STATE_ON
    assert all(isinstance(f, Request) for f in m.frames_written_since(killed_at))
    assert_always(m, magnet_changes=1)


def test_controller_stopped_while_holding_resumes_the_hold_from_where_the_arm_is(matrix: Any):
    m: Matrix = matrix()
    holding_a_load(m)
    controller_signal(m, signal.SIGSTOP)
    try:
        m.pump(2.0)
    finally:
        controller_signal(m, signal.SIGCONT)
    m.pump(2.0)
    status = m.obs.fresh_status()
    assert status.arm_state == ST["HOLDING"]
    assert m.board.magnet_holding()
    assert_always(m, magnet_changes=1)


def test_a_forged_refusal_of_info_does_not_clear_a_wrong_servo_fault(matrix: Any):
    """An AX-18A fitted for servo 2 is a fault; a REFUSAL of INFO_REQUEST appearing on the line
    afterwards (forged, or a confused board) is no older firmware and clears nothing."""
    m: Matrix = matrix()
    swap_servo_2(m, 18)
    forged = RefusalReport(NO_SEQ, RefusalReason.UNKNOWN_ID, MsgId.INFO_REQUEST)
    n = len(m.gcs.received)
    forged_at = time.time()
    m.board.inject(encode(forged))
    m.pump(1.5)
    ack = m.capture((0.05, 0.0, 0.25), 0)
    m.pump(1.0)
    assert m.truth.moved(forged_at) < STILL_TICKS
    assert ack.result != ACCEPTED and ack.result_param2 == dialect.PAYLOAD_REFUSAL_BOARD_FAULT
    assert m.obs.fresh_status().arm_state == ST["FAULT"]
    assert said(m, n, "refused INFO_REQUEST after"), "said (a STATUSTEXT's first 50 characters)"
    assert_always(m)


def test_with_every_info_lost_nothing_moves_even_with_a_wrong_servo_fitted(tmp_path: Path):
    """The board never answers INFO_REQUEST (every frame lost) and servo 2 is an AX-18A: the arm
    stays BOOTING, a MOVE is refused, the horns stand still; the link keeps asking."""
    system = BoardHereSystem(tmp_path / "s", ("--servo-model", "2=18", "--lose-info-requests"))
    try:
        system.start()
        gcs = system.gcs = system.station()
        wait_for("the arm's heartbeat", lambda: gcs.target, 30.0, lambda: gcs.pump(0.05))
        assert gcs.run("control", MAV_CMD_PAYLOAD_CONTROL, (1.0,)).result == ACCEPTED
        obs = system.observer()
        m = Matrix(system, gcs, obs)
        m.status("board status heard", lambda s: s.board_age_ms < 1000, 10.0)
        m.pump(2.5)
        started = time.time()
        assert m.obs.fresh_status().arm_state == ST["BOOTING"]
        ack = m.capture((0.05, 0.0, 0.25), 0)
        assert ack.result != ACCEPTED
        assert ack.result_param2 == dialect.PAYLOAD_REFUSAL_BUSY
        m.pump(1.0)
        assert m.truth.moved(started) < STILL_TICKS
        assert m.board.counters.info_requests_lost >= 3, "asked again each second"
        frames = m.frames_written_since(started)
        assert frames and all(f == InfoRequest() for f in frames), "nothing but INFO_REQUEST"
        system.check_alive()
    finally:
        print(system.diagnostics())
        system.close()


def swap_servo_2(m: Matrix, model: int) -> None:
    """Servo 2 unplugged, a servo of Model Number ``model`` plugged in its place with the same
    id; returns once the controller has said it is not an AX-12A."""
    m.board.set_servo_fault(1, silent=True)
    m.status("FAULT", lambda s: s.arm_state == ST["FAULT"])
    m.board.set_servo_model(1, model)
    n = len(m.gcs.received)
    m.board.set_servo_fault(1, silent=False)
    text = f"servo 2 is model {model}"
    wait_for(
        "the controller to say the servo is not an AX-12A", lambda: said(m, n, text), 5.0, m.pump
    )


def said(m: Matrix, after: int, text: str) -> Any:
    """The first STATUSTEXT containing ``text`` received after index ``after``."""
    return next(
        (t for t in m.gcs.received[after:] if t.get_type() == "STATUSTEXT" and text in t.text),
        None,
    )
