"""MAVSDK 4.1, unmodified, driving the arm (tests only): one scenario, one JSON line per step.

    python -m tests.clients.mavsdk_client --url udpout://127.0.0.1:PORT [--autopilot] SCENARIO

Run in a child process because libmavsdk runs in-process: a client crash (``std::future_error``,
SIGSEGV) must show as this process's exit status, not take the test runner down. Scenarios:

``gripper``  Gripper.grab(1), then release(1), each result with its duration (s).
``refused``  one Gripper.grab(1) (the test has another sender hold control).
``params``   Param on the arm's component: get / set / get_all, a refused and an unknown one.
``direct``   MavlinkDirect with the dialect XML: PAYLOAD_ARM_STATUS seen, the arm's commands.

Each line is ``{"step": ..., "result": ..., ...}``; the last is ``{"step": "end"}``.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from importlib import resources
from typing import Any

from mavsdk.autopilot import Autopilot
from mavsdk.component_type import ComponentType
from mavsdk.mavsdk import Configuration, Mavsdk
from mavsdk.plugins.gripper.gripper import Gripper, GripperError
from mavsdk.plugins.mavlink_direct.mavlink_direct import MavlinkDirect, MavlinkMessage
from mavsdk.plugins.param.param import Param, ParamError, ProtocolVersion

ARM_COMPID = 50
MOVE, PARK, CONTROL = 47100, 47102, 47104


def emit(step: str, **fields: Any) -> None:
    print(json.dumps({"step": step, **fields}), flush=True)


def connect(url: str, autopilot: bool, timeout_s: float = 10.0) -> tuple[Mavsdk, Any]:
    """A ground-station MAVSDK instance and the system that holds the arm's component (and,
    with ``autopilot``, its autopilot: MAVSDK picks the parameter encoding from its HEARTBEAT,
    so an application waits for it before reading parameters)."""
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    mavsdk.add_any_connection(url)
    wanted = {ARM_COMPID, 1} if autopilot else {ARM_COMPID}
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for system in mavsdk.get_systems():
            known = not autopilot or system.autopilot_type() != Autopilot.GENERIC
            if wanted <= set(system.component_ids()) and known:
                return mavsdk, system
        time.sleep(0.05)
    raise SystemExit(f"no system with components {sorted(wanted)} within {timeout_s} s")


def timed(call: Any) -> tuple[str, float]:
    start = time.monotonic()
    try:
        result = call()
        name = getattr(result, "name", str(result))
    except (GripperError, ParamError) as exc:
        name = exc.result.name
    return name, round(time.monotonic() - start, 3)


def gripper(system: Any) -> None:
    grip = Gripper(system)
    # From the EPM's full duty budget a grab and a release go at once; a third action would wait
    # for the EPM's limiter (about 22 s a grab-and-release cycle: docs/board-protocol.md), longer
    # than MAVSDK's command timeout.
    for action in ("grab", "release"):
        result, took = timed(lambda a=action: getattr(grip, a)(1))
        emit(action, result=result, seconds=took)
    time.sleep(1.5)  # a late second ACK would crash libmavsdk in this window


def refused(system: Any) -> None:
    """One grab while another sender holds control: a refusal, not a timeout."""
    result, took = timed(lambda: Gripper(system).grab(1))
    emit("grab", result=result, seconds=took)
    time.sleep(1.0)


def arm_param(system: Any) -> Param:
    """MAVSDK's Param plugin on the arm's component."""
    param = Param(system)
    try:
        param.select_component(ARM_COMPID, ProtocolVersion.V1)
    except ParamError as exc:  # libmavsdk 4.1 selects the component, then returns Unknown
        if exc.result.name != "UNKNOWN":
            raise
    return param


def params(system: Any) -> None:
    param = arm_param(system)
    for name in ("ARM_J1_SIGN", "ARM_J1_SERVO_ID", "MAV_COMPID"):
        try:
            emit("get_int", name=name, result="SUCCESS", value=param.get_param_int(name))
        except ParamError as exc:
            emit("get_int", name=name, result=exc.result.name)
    for name, value in (("ARM_J1_SIGN", -1), ("ARM_J1_SIGN", 1), ("ARM_J1_SERVO_ID", 7)):
        result, took = timed(lambda n=name, v=value: param.set_param_int(n, v))
        emit("set_int", name=name, value=value, result=result, seconds=took)
        emit("get_int", name=name, result="SUCCESS", value=param.get_param_int(name))
    result, _ = timed(lambda: param.set_param_int("ARM_J1_SERVO_ID", 1))
    emit("set_int", name="ARM_J1_SERVO_ID", value=1, result=result)
    result, took = timed(lambda: param.set_param_float("TILT_MAX_DEG", 1000.0))
    emit("set_float", name="TILT_MAX_DEG", value=1000.0, result=result, seconds=took)
    emit("get_float", name="TILT_MAX_DEG", value=param.get_param_float("TILT_MAX_DEG"))
    result, took = timed(lambda: param.get_param_float("NO_SUCH_PARAM"))
    emit("get_float", name="NO_SUCH_PARAM", result=result, seconds=took)
    result, took = timed(lambda: param.set_param_float("NO_SUCH_PARAM", 1.0))
    emit("set_float", name="NO_SUCH_PARAM", result=result, seconds=took)
    every = param.get_all_params()
    emit(
        "get_all",
        ints={p.name: p.value for p in every.int_params},
        floats=len(every.float_params),
    )


def dialect_xml() -> str:
    """The payload-ctrl dialect, with the XML it includes inlined where MAVSDK looks for them."""
    return (resources.files("mavlink_defs") / "payload_ctrl.xml").read_text(encoding="utf-8")


def direct(system: Any) -> None:
    link = MavlinkDirect(system)
    link.load_custom_xml(dialect_xml())
    seen = threading.Event()
    status: dict[str, Any] = {}

    def on_status(message: MavlinkMessage, _user: Any) -> None:
        status.update(json.loads(message.fields_json))
        seen.set()

    link.subscribe_message("PAYLOAD_ARM_STATUS", on_status)
    emit("status", seen=seen.wait(5.0), magnet_state=status.get("magnet_state"))
    for step, command, args in (
        ("take control", CONTROL, (1.0,)),
        ("move", MOVE, (12.0, 0.0, 0.0, 0.0, 0.08, 0.02, 0.24)),
        ("out of reach", MOVE, (12.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0)),
        ("park", PARK, ()),
        ("release control", CONTROL, (2.0,)),
    ):
        fields = {
            "target_system": system.get_system_id(),
            "target_component": ARM_COMPID,
            "command": command,
            "confirmation": 0,
            **{f"param{i + 1}": (args[i] if i < len(args) else 0.0) for i in range(7)},
        }
        start = time.monotonic()
        ack = link.send_command(MavlinkMessage("COMMAND_LONG", fields_json=json.dumps(fields)))
        answer = json.loads(ack.fields_json)
        emit(
            step,
            result=answer.get("result"),
            reason=answer.get("result_param2"),
            seconds=round(time.monotonic() - start, 3),
        )


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--url", required=True)
    parser.add_argument("--autopilot", action="store_true", help="wait for the autopilot too")
    parser.add_argument("scenario", choices=("gripper", "refused", "params", "direct"))
    args = parser.parse_args()
    mavsdk, system = connect(args.url, args.autopilot)
    emit(
        "connected",
        system=system.get_system_id(),
        components=sorted(system.component_ids()),
        autopilot=str(system.autopilot_type()),
    )
    scenarios = {"gripper": gripper, "refused": refused, "params": params, "direct": direct}
    scenarios[args.scenario](system)
    emit("end")
    mavsdk.destroy()
    sys.stdout.flush()


if __name__ == "__main__":
    main()
