"""MAVProxy 1.8.75, unmodified and headless, with ``module load payload`` (this package's
module): the arm's commands, parameters and status, ``long DO_GRIPPER``, MAVProxy's own
``arm`` still there; directly, through the simulated vehicle, and over a lossy relay; and with
another gripper beating beside the arm."""

import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from payload_ctrl.config.params import param_defs
from payload_ctrl.tools.dialect import install
from tests.clients.mavproxy_session import MavproxySession
from tests.clients.system import ArmSystem, arm_and_another_gripper, arm_system

pytestmark = pytest.mark.slow

TOPOLOGIES: dict[str, dict[str, Any]] = {
    "direct": {},
    "vehicle": {"vehicle": True},
    "lossy": {"loss": 0.1, "seed": 5},
}
DIALECT_OPTION = {"direct": ("--dialect", "payload_ctrl")}
"""Directly, MAVProxy runs with the installed dialect (``payload-ctrl dialect --install``);
elsewhere with its own, which the module extends."""


@pytest.fixture(scope="module", params=list(TOPOLOGIES))
def session(request: Any, tmp_path_factory: Any) -> Iterator[tuple[MavproxySession, ArmSystem]]:
    tmp: Path = tmp_path_factory.mktemp(f"mavproxy-{request.param}")
    install()
    with arm_system(tmp, **TOPOLOGIES[request.param]) as arm:
        extra = DIALECT_OPTION.get(request.param, ())
        mp = MavproxySession(arm.pymavlink_url, tmp, ("cmdlong", "arm", "payload"), extra)
        try:
            mp.loaded("payload")
            yield mp, arm
        finally:
            mp.close()


def until_answered(mp: MavproxySession, line: str, answer: str, tries: int = 3) -> str:
    """Send ``line`` until ``answer`` shows (a lossy link may lose the command or its ACK;
    MAVProxy's module, like a person, sends again)."""
    for _ in range(tries - 1):
        try:
            return mp.run(line, answer, timeout_s=4.0)
        except AssertionError:
            continue
    return mp.run(line, answer, timeout_s=4.0)


def status_shows(mp: MavproxySession, text: str, timeout_s: float = 5.0) -> None:
    """``arm status`` until its line shows ``text``."""
    deadline = time.monotonic() + timeout_s
    while text not in (line := mp.run("arm status", "payload: arm ")):
        assert time.monotonic() < deadline, line
        time.sleep(0.2)


def test_the_module_drives_the_arm(session):
    mp, arm = session
    status_shows(mp, "arm PARKED", timeout_s=15.0)
    until_answered(mp, "arm control take", "payload: control: ACCEPTED")
    until_answered(mp, "arm move 0.08 0.02 0.24", "payload: move: ACCEPTED")
    until_answered(mp, "magnet grab", "payload: magnet: ACCEPTED")
    until_answered(mp, "arm move 0.5 0 0", "payload: move: DENIED (OUT_OF_REACH)")
    if not arm.loss:  # MAVProxy joins the STATUSTEXT chunks: the reason is whole
        reason = mp.expect("MOVE: out of reach")
        assert "links reach" in reason and len(reason.split("MOVE: ", 1)[1]) > 50
    status_shows(mp, "magnet ON")
    until_answered(mp, "arm park", "payload: park: ACCEPTED")
    # MAVProxy's own `long`, by name (it prints ACKs of its primary vehicle only: once the
    # autopilot is heard, the module's line shows the arm's answer). Through an autopilot
    # `long` goes to the autopilot (its own gripper) unless the target is the arm.
    if arm.vehicle:
        mp.send("set target_component 50")
    until_answered(mp, "long DO_GRIPPER 1 0", "payload: magnet: ACCEPTED")  # release
    until_answered(mp, "long MAV_CMD_PAYLOAD_STOP", "payload: stop: ACCEPTED")
    mp.send("set target_component 0")
    until_answered(mp, "arm control release", "payload: control: ACCEPTED")
    mp.run("arm bits", "all")  # MAVProxy's own arming command is still there
    # the dialect's own status is decoded on a direct link; through an autopilot, the mirror
    source = mp.run("arm status", "state from")
    assert source.endswith("mirror" if arm.vehicle else "PAYLOAD_ARM_STATUS")


def test_the_arm_parameters_without_setting_targets(session):
    mp, _arm = session
    for _ in range(3):
        mp.send("arm param fetch")
        try:
            mp.expect(f"{len(param_defs())} parameters received", timeout_s=5.0)
            break
        except AssertionError:
            mp.run("arm param show", "parameters")  # lossy: see what came
    else:
        raise AssertionError("parameters never complete")
    assert "ARM_J1_SIGN      1" in mp.run("arm param show ARM_J1_SIGN", "ARM_J1_SIGN")
    until_answered(mp, "arm param set ARM_J1_SIGN -1", "payload: ARM_J1_SIGN = -1")
    until_answered(mp, "arm param set ARM_J1_SIGN 1", "payload: ARM_J1_SIGN = 1")
    until_answered(mp, "arm param set MAV_GRIP_INST 2", "payload: MAV_GRIP_INST = 2")  # UINT8
    until_answered(mp, "arm param set MAV_GRIP_INST 1", "payload: MAV_GRIP_INST = 1")
    refused = until_answered(mp, "arm param set TILT_MAX_DEG 1000", "TILT_MAX_DEG: MAV_PARAM_ERROR")
    assert "VALUE_OUT_OF_RANGE" in refused
    until_answered(mp, "arm param set NO_SUCH_PARAM 1", "NO_SUCH_PARAM: MAV_PARAM_ERROR_DOES_NOT")


BAD_VALUES = [
    ("MAV_GRIP_INST", "2.7", "2.7 is not an integer"),  # INT32 on the wire: never truncated
    ("MAV_GRIP_INST", "nan", "nan is not a finite number"),
    ("MAV_GRIP_INST", "-inf", "-inf is not a finite number"),
    (
        "MAV_GRIP_INST",
        "1e10",
        "10000000000 does not fit the parameter type (-2147483648..2147483647)",
    ),
    ("TILT_MAX_DEG", "inf", "inf is not a finite number"),
    ("TILT_MAX_DEG", "1e39", "1e+39 does not fit a float32"),
    ("TILT_MAX_DEG", "ten", "'ten' is not a number"),
]


def shown(mp: MavproxySession, name: str) -> str:
    """The lines ``arm param show NAME`` printed."""
    mark = len(mp.seen)
    mp.send(f"arm param show {name}")
    while not re.search(r"payload: \d+/\d+ parameters$", mp.expect(" parameters")):
        continue  # a fetch's lines, not the show's own last one
    return "\n".join(mp.seen[mark:])


def test_a_value_the_parameter_cannot_take_is_one_clear_line_and_nothing_is_sent(session):
    mp, _arm = session
    status_shows(mp, "link ok", timeout_s=15.0)
    for _ in range(4):  # the parameter's type (INT32) is known once it was fetched
        if "MAV_GRIP_INST    1" in shown(mp, "MAV_GRIP_INST"):
            break
        mp.send("arm param fetch")
        time.sleep(3.0)
    mark = len(mp.seen)
    for name, value, _why in BAD_VALUES:
        mp.send(f"arm param set {name} {value}")
    time.sleep(2.0)  # an answer to anything sent would come now
    values = shown(mp, "MAV_GRIP_INST") + shown(mp, "TILT_MAX_DEG")
    after = mp.seen[mark:]
    assert "MAV_GRIP_INST    1" in values and "TILT_MAX_DEG     30" in values, after
    assert not [x for x in after if " = " in x or "MAV_PARAM_ERROR" in x], after  # no answer
    assert not [x for x in after if "ERROR" in x or "Traceback" in x or "Error" in x], after
    said = [x.split("payload: ", 1)[1] for x in after if ": nothing sent" in x]
    assert said == [f"{name}: {why}: nothing sent" for name, _value, why in BAD_VALUES], after


def test_the_module_stays_on_its_arm_and_every_stop_reaches_it_while_another_gripper_beats(
    tmp_path,
):
    with arm_and_another_gripper(tmp_path) as (arm, start_other):
        mp = MavproxySession(arm.pymavlink_url, tmp_path, ("payload",))
        try:
            mp.loaded("payload")
            status_shows(mp, "arm PARKED", timeout_s=20.0)  # bound: the only gripper heard
            other = start_other()
            mp.run("arm control take", "payload: control: ACCEPTED")
            start = arm.still()
            down = f"arm move {start[0]:.4f} {start[1]:.4f} {start[2] + 0.04:.4f}"
            arm.stop_during_moves(
                start_move=lambda: mp.send(down),
                stop=lambda: mp.send("arm stop"),
                park=lambda: mp.send("arm park"),
            )
            assert other.to_it == []  # nothing went to the other address
            assert any("another gripper at 2/50, ignored: bound to 1/50" in x for x in mp.seen)
            mp.run("arm target", "payload: arm 1/50")
            assert "2/50" in mp.expect("other grippers heard, ignored")
            assert "OTHER GRIPPERS 1" in mp.run("arm status", "OTHER GRIPPERS")
        finally:
            mp.close()
