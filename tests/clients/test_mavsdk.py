"""MAVSDK 4.1 (the pip ``mavsdk`` package, libmavsdk in-process), unmodified, against the real
process: directly, through the simulated vehicle (ArduPilot-like: C-cast parameters, dialect
messages dropped), and over a relay that loses 10 % of packets each way (seeded)."""

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from payload_ctrl.config.params import param_defs
from sitl_scripts.ground_station import MAV_CMD_PAYLOAD_CONTROL, GroundStation
from tests.clients.system import ArmSystem, arm_system, run_client

pytestmark = pytest.mark.slow

LOSSY_SEED = 14
"""Loses parameter messages (PARAM_VALUE 3rd, 14th...; a PARAM_SET; heartbeats, statuses) and,
late, COMMAND_LONG / COMMAND_ACK of the direct commands, but none of the Gripper scenario's:
MAVSDK's Gripper gives a command 2 s (4 sends 0.5 s apart) and the magnet takes about 1 s, so
whether a lost DO_GRIPPER answer is made good by a later retransmission (answered at once, the
magnet being in the asked state) depends on the machine's load (docs/mavlink.md, Clients)."""
TOPOLOGIES: dict[str, dict[str, Any]] = {
    "direct": {},
    "vehicle": {"vehicle": True},
    "lossy": {"loss": 0.1, "seed": LOSSY_SEED},
    "lossy vehicle": {"vehicle": True, "loss": 0.1, "seed": LOSSY_SEED},
}


@pytest.fixture(scope="module", params=list(TOPOLOGIES))
def system(request: Any, tmp_path_factory: Any) -> Iterator[ArmSystem]:
    tmp: Path = tmp_path_factory.mktemp(request.param.replace(" ", "-"))
    with arm_system(tmp, **TOPOLOGIES[request.param]) as arm:
        yield arm
    assert bool(arm.lost) == (arm.loss > 0), arm.lost  # the lossy relay did lose packets


def mavsdk(system: ArmSystem, scenario: str) -> list[dict[str, Any]]:
    wait = ["--autopilot"] if system.vehicle else []
    done = run_client("tests.clients.mavsdk_client", "--url", system.mavsdk_url, *wait, scenario)
    steps = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    assert done.returncode == 0, (done.returncode, steps, done.stderr[-2000:])
    assert steps and steps[-1]["step"] == "end", steps
    return steps


def test_gripper_grab_and_release_report_the_true_result_and_never_crash(system: ArmSystem):
    steps = mavsdk(system, "gripper")
    actions = [s for s in steps if s["step"] in ("grab", "release")]
    assert [s["result"] for s in actions] == ["SUCCESS"] * 2, actions


@pytest.mark.parametrize("system", ["direct"], indirect=True)  # a second ground station
def test_a_refusal_shows_as_a_refusal_not_a_timeout(system: ArmSystem):
    other = GroundStation(system.pymavlink_url, sysid=254)
    try:
        other.wait_for_arm()
        assert other.command("take control", MAV_CMD_PAYLOAD_CONTROL, (1.0,)) == 0
        steps = mavsdk(system, "refused")
        (grab,) = [s for s in steps if s["step"] == "grab"]
        assert grab["result"] == "FAILED"  # DENIED, reason NOT_IN_CONTROL (result 10: TIMEOUT)
    finally:
        assert other.command("release control", MAV_CMD_PAYLOAD_CONTROL, (2.0,)) == 0
        other.link.close()


def test_params_of_the_arm_component(system: ArmSystem):
    steps = mavsdk(system, "params")
    gets = {(s["name"], i): s for i, s in enumerate(steps) if s["step"] == "get_int"}
    values = [(name, s["value"]) for (name, _), s in sorted(gets.items(), key=lambda kv: kv[0][1])]
    assert values == [
        ("ARM_J1_SIGN", 1), ("ARM_J1_SERVO_ID", 1), ("MAV_COMPID", 50),  # UINT8 ones too
        ("ARM_J1_SIGN", -1), ("ARM_J1_SIGN", 1), ("ARM_J1_SERVO_ID", 7),
    ]  # fmt: skip
    sets = [s for s in steps if s["step"] in ("set_int", "set_float")]
    assert [s["result"] for s in sets] == [
        "SUCCESS", "SUCCESS", "SUCCESS", "SUCCESS", "VALUE_OUT_OF_RANGE", "DOES_NOT_EXIST",
    ]  # fmt: skip
    unknown = next(s for s in steps if s["step"] == "get_float" and s["name"] == "NO_SUCH_PARAM")
    assert unknown["result"] == "DOES_NOT_EXIST"
    kept = next(s for s in steps if s["step"] == "get_float" and s["name"] == "TILT_MAX_DEG")
    assert kept["value"] == 30.0
    (every,) = [s for s in steps if s["step"] == "get_all"]
    assert every["ints"]["ARM_J1_SIGN"] == 1 and every["ints"]["MAV_GRIP_INST"] == 1
    assert len(every["ints"]) + every["floats"] == len(param_defs())  # UINT8 ones included


def test_mavlink_direct_with_the_dialect_xml(system: ArmSystem):
    steps = {s["step"]: s for s in mavsdk(system, "direct")}
    # the dialect's status crosses a direct link; an autopilot drops it (docs/mavlink.md)
    assert steps["status"]["seen"] is (not system.vehicle)
    assert steps["take control"]["result"] == 0
    assert steps["move"]["result"] == 0
    assert (steps["out of reach"]["result"], steps["out of reach"]["reason"]) == (2, 4)
    assert steps["park"]["result"] == 0
    assert steps["release control"]["result"] == 0
