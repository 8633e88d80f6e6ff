"""Any value a PARAM_SET accepts, saved and reloaded, gives a process that works.

For a parameter and a value (its range's bounds, tiny and huge numbers, anything in between),
the value goes through the parameter table as a PARAM_SET would and, if accepted, is saved; a
new process is started from the saved file on a real pty and a real UDP port and run for 6 s of
its own time (a synthetic clock, so the test is quick and does not depend on the load): it must
heartbeat, stream its status, see the board and accept a MOVE (to a point near the park pose
that the controller's own checks take: a geometry may well refuse some points, but never all).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import socket
import tempfile
import tty
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.ports import Endpoints
from payload_ctrl.app.process import PayloadProcess
from payload_ctrl.app.wiring import controller_settings
from payload_ctrl.config import Config, load_config
from payload_ctrl.config.params import ParamTable, float32, param_defs
from payload_ctrl.core.controller import Controller
from payload_ctrl.core.events import (
    BoardCommandOut,
    BoardFlags,
    BoardIdentity,
    BoardStatus,
    MagnetAction,
    MagnetState,
    MoveRequest,
    Requester,
    RequestState,
    RequestUpdate,
    StopRequest,
    TargetFrame,
)
from payload_ctrl.kinematics.forward import forward
from payload_ctrl.tools.demo import free_udp_port
from tests.app.parked import healthy_info, status_at

DEFS = {d.name: d for d in param_defs()}
EXTREMES = (1e-45, -1e-45, 1e-7, 0.0, 1.0, -1.0, 3.4e38, -3.4e38, 1e6)
RUN_S = 6.0
STEP_S = 0.01
MOVE_AT_S = 1.0
IN_PROGRESS, ACCEPTED = 5, 0


def park_ticks(config: Config) -> tuple[int, int, int]:
    """The servo ticks of the configured park pose (where a board for this arm parks)."""
    arm = config.to_arm_model()
    q = arm.park_rad
    j = arm.joints
    return (j[0].angle_to_tick(q[0]), j[1].angle_to_tick(q[1]), j[2].angle_to_tick(q[2]))


def movable_target(config: Config) -> tuple[float, float, float]:
    """A BODY_FRD point the controller's own checks take from the park pose: the parked
    end-effector, else one a few degrees of joint travel away (a move to where the arm is may
    pick the other elbow, whose way leaves the region). Fails if there is none: no move at all."""
    arm = config.to_arm_model()
    park = arm.park_rad
    core = Controller(controller_settings(config))
    at_park = BoardStatus(park, (False,) * 3, MagnetState.OFF, (0, 0, 0), 0, 1, BoardFlags.NONE)
    ids = (arm.joints[0].servo_id, arm.joints[1].servo_id, arm.joints[2].servo_id)
    step = math.radians(5.0)
    offsets = [(0, 0, 0)] + [
        (a, b, c) for a in (0, -1, 1) for b in (0, -1, 1, -2, 2) for c in (0, -1, 1, -2, 2)
    ]
    for n, (a, b, c) in enumerate(offsets, start=1):
        q = (park[0] + a * step, park[1] + b * step, park[2] + c * step)
        target = forward(arm, q).end_effector
        move = MoveRequest(n, Requester(255, 190), TargetFrame.BODY_FRD, target,
                           MagnetAction.KEEP, False)  # fmt: skip
        core.step(0.1 * n, at_park)
        core.step(0.1 * n, BoardIdentity((1, 1, 0), 0, ids, (12, 12, 12)))
        for out in core.step(0.1 * n, move):
            if isinstance(out, RequestUpdate) and out.state is RequestState.IN_PROGRESS:
                return target
        for out in core.step(0.1 * n, StopRequest(1000 + n, Requester(255, 190))):
            if isinstance(out, BoardCommandOut):  # the board takes the stop, as a board does
                at_park = dataclasses.replace(at_park, last_seq=out.seq)
    raise AssertionError("the controller takes no move near the park pose")


def run_process(config_path: Path) -> dict[str, Any]:
    """Start a process on ``config_path``, drive it for ``RUN_S``; what a ground station saw."""
    config = load_config(config_path)
    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    port = free_udp_port()
    clock = [0.0]
    process = PayloadProcess(
        config,
        config_path,
        Endpoints(f"udpin:127.0.0.1:{port}", os.ttyname(slave)),
        clock=lambda: clock[0],
    )
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)
    mav = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.robust_parsing = True
    seen: dict[str, Any] = {"HEARTBEAT": 0, "PAYLOAD_ARM_STATUS": 0, "acks": [], "boards": 0}
    target = (config.mavlink.sysid or 1, config.mavlink.compid)
    ee = movable_target(config)
    joints = config.to_arm_model().joints
    board_status = status_at(park_ticks(config)) + healthy_info(
        (joints[0].servo_id, joints[1].servo_id, joints[2].servo_id)
    )
    try:
        sock.sendto(mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav), ("127.0.0.1", port))
        steps = int(RUN_S / STEP_S)
        for k in range(steps):
            now = clock[0] = k * STEP_S
            if k % 5 == 0:  # the board's 20 Hz status
                os.write(master, board_status)
            if k == int(MOVE_AT_S / STEP_S):
                move = mav.command_long_encode(*target, 47100, 0, 12, 0, 0, 0, *ee)
                sock.sendto(move.pack(mav), ("127.0.0.1", port))
            process.step(now)
            with contextlib.suppress(BlockingIOError):
                os.read(master, 4096)
            while True:
                try:
                    data = sock.recv(65536)
                except BlockingIOError:
                    break
                for msg in mav.parse_buffer(data) or []:
                    kind = msg.get_type()
                    if kind in ("HEARTBEAT", "PAYLOAD_ARM_STATUS"):
                        seen[kind] += 1
                    if kind == "PAYLOAD_ARM_STATUS" and msg.board_age_ms < 65535:
                        seen["boards"] += 1
                    if kind == "COMMAND_ACK" and msg.command == 47100:
                        seen["acks"].append(msg.result)
    finally:
        process.close()
        sock.close()
        os.close(master)
        os.close(slave)
    return seen


def values(name: str) -> st.SearchStrategy[float]:
    """What a PARAM_SET of ``name`` may carry: its range's bounds, tiny and huge numbers, and
    anything inside its range, as float32."""
    d = DEFS[name]
    lo, hi = d.min_value, d.max_value
    bounds = tuple(v for v in (lo, hi) if math.isfinite(v) and abs(v) < 3.4e38)
    inside = st.floats(max(lo, -3.4e38), min(hi, 3.4e38))
    return st.one_of(st.sampled_from(EXTREMES + bounds), inside).map(float32)


def check(name: str, value: float) -> None:
    """Set ``name`` to ``value`` in a file; if accepted, a process started from it must work."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "payload-ctrl.toml"
        text = "# the user's file\n[log]\ntlog_path = ''\n"
        path.write_text(text, encoding="utf-8")
        table = ParamTable(load_config(path), path)
        accepted, in_force, _why = table.set(name, value)
        if not accepted:
            assert path.read_text(encoding="utf-8") == text  # a refusal changes nothing
            return
        assert ParamTable(load_config(path)).get(name) == in_force
        seen = run_process(path)
        assert seen["HEARTBEAT"] >= 2, (name, value, seen)
        assert seen["PAYLOAD_ARM_STATUS"] >= 2, (name, value, seen)
        assert seen["boards"] >= 1, (name, value, seen)
        assert seen["acks"] and seen["acks"][0] in (IN_PROGRESS, ACCEPTED), (name, value, seen)


@pytest.mark.parametrize("name", sorted(DEFS))
@settings(
    max_examples=4,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(data=st.data())
def test_an_accepted_value_of_each_parameter_never_bricks_the_next_start(
    name: str, data: st.DataObject
):
    check(name, data.draw(values(name), label="value"))


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("HB_RATE_HZ", 1e-45),
        ("STAT_RATE_HZ", 1e-45),
        ("BRD_TIMEOUT_S", 1e-45),
        ("MOVE_TOL_DEG", 1e-45),
        ("ATT_STALE_S", 1e-45),
        ("HOLD_RATE_HZ", 1e-45),
        ("LOG_FLUSH_S", 3.4e38),
    ],
)
def test_the_values_that_bricked_the_next_start(name: str, value: float):
    check(name, float32(value))
