"""A scripted ground station: finds the arm, takes control and runs a capture cycle.

It speaks only standard MAVLink (COMMAND_LONG with the dialect's command numbers, COMMAND_ACK,
NAMED_VALUE_INT / DEBUG_VECT mirrors), so it works through an autopilot that drops the dialect's
own messages. Commands are sent the way MAVSDK does: wait for the ACK (IN_PROGRESS restarts the
wait), retry with ``confirmation`` + 1, at most three times.

Run: ``python -m sitl_scripts.ground_station --link udpout:127.0.0.1:14550``.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from typing import Any

from pymavlink import mavutil

from payload_ctrl.core.events import MagnetAction
from payload_ctrl.mavlink.ids import GRIPPER_ACTION_GRAB, GRIPPER_ACTION_RELEASE
from payload_ctrl.tools.args import Parser, mavlink_url, number, vector3, writable_file

MAV_TYPE_GRIPPER = 48
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
MAV_CMD_DO_GRIPPER = 211
MAV_CMD_PAYLOAD_MOVE = 47100
MAV_CMD_PAYLOAD_HOLD = 47101
MAV_CMD_PAYLOAD_PARK = 47102
MAV_CMD_PAYLOAD_STOP = 47103
MAV_CMD_PAYLOAD_CONTROL = 47104
FRAME_BODY_FRD = 12
FRAME_LEVEL = 20
MAGNET_KEEP = int(MagnetAction.KEEP)
MAGNET_GRAB = int(MagnetAction.GRAB)
MAGNET_RELEASE = int(MagnetAction.RELEASE)
"""MOVE / HOLD param 2 (PAYLOAD_MAGNET_ACTION: 0 keep, 1 grab, 3 release)."""
GRIPPER_RELEASE, GRIPPER_GRAB = GRIPPER_ACTION_RELEASE, GRIPPER_ACTION_GRAB

NO_ANSWER = -1
"""What ``GroundStation.command`` returns when no final COMMAND_ACK came."""
RESULT_NAMES = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
    10: "NOT_IN_CONTROL",
}
ARM_STATES = ["BOOTING", "PARKED", "IDLE", "MOVING", "HOLDING", "FAULT"]
MAGNET_STATES = ["OFF", "MAGNETISING", "ON", "DEMAGNETISING", "UNKNOWN"]


@dataclass
class Event:
    """One line of the timeline: seconds since the start, what, and details."""

    t_s: float
    what: str
    detail: dict[str, Any] = field(default_factory=dict)


class GroundStation:
    """A minimal ground station over one pymavlink link (sysid 255, compid 190)."""

    ack_wait_s = 1.5
    """How long each send of a command waits for its answer (s; IN_PROGRESS restarts it)."""
    arm_wait_s = 15.0
    """How long to wait for an arm's HEARTBEAT (s; ``--arm-wait-s``)."""

    def __init__(self, url: str, sysid: int = 255, compid: int = 190) -> None:
        os.environ["MAVLINK20"] = "1"  # mavutil picks the wire protocol from the environment
        self.link = mavutil.mavlink_connection(
            url, source_system=sysid, source_component=compid, dialect="common"
        )
        self.link.mav.robust_parsing = True
        self.start = time.monotonic()
        self.timeline: list[Event] = []
        self.target: tuple[int, int] | None = None
        self.arm_state = "?"
        self.magnet_state = "?"
        self.joints: tuple[float, float, float] | None = None
        self.states_heard = 0
        """PC_STATE mirrors received so far."""
        self.flags = 0
        """The latest PC_FLAGS mirror (PAYLOAD_STATUS_FLAGS)."""
        self.flags_heard = 0
        """PC_FLAGS mirrors received so far."""
        self.last_result_param2 = 0
        """The last final COMMAND_ACK's result_param2 (the arm's PAYLOAD_REFUSAL)."""
        self._next_heartbeat = 0.0

    def now(self) -> float:
        return time.monotonic() - self.start

    def log(self, what: str, **detail: Any) -> None:
        self.timeline.append(Event(round(self.now(), 3), what, detail))

    def pump(self, seconds: float) -> list[Any]:
        """Receive for ``seconds``, keeping heartbeats going; returns the messages seen."""
        end = time.monotonic() + seconds
        seen: list[Any] = []
        while True:
            if time.monotonic() >= self._next_heartbeat:
                self._next_heartbeat = time.monotonic() + 1.0
                self.link.mav.heartbeat_send(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, 4)
            msg = self.link.recv_msg()
            if msg is None:
                if time.monotonic() >= end:
                    return seen
                time.sleep(0.002)
                continue
            seen.append(msg)
            self._observe(msg)

    def _observe(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.type == MAV_TYPE_GRIPPER and self.target is None:
            self.target = (msg.get_srcSystem(), msg.get_srcComponent())
            self.log("arm found", sysid=self.target[0], compid=self.target[1])
        elif kind == "NAMED_VALUE_INT" and msg.name == "PC_STATE":
            self.states_heard += 1
            arm = ARM_STATES[msg.value & 0xFF] if (msg.value & 0xFF) < 6 else "?"
            mag = (msg.value >> 8) & 0xFF
            magnet = MAGNET_STATES[mag] if mag < 5 else "?"
            if (arm, magnet) != (self.arm_state, self.magnet_state):
                self.arm_state, self.magnet_state = arm, magnet
                self.log("state", arm=arm, magnet=magnet)
        elif kind == "NAMED_VALUE_INT" and msg.name == "PC_FLAGS":
            self.flags = msg.value
            self.flags_heard += 1
        elif kind == "DEBUG_VECT" and msg.name == "PC_JOINTS":
            self.joints = (msg.x, msg.y, msg.z)
        elif kind == "STATUSTEXT":
            self.log("statustext", text=msg.text)

    def wait_for_arm(self, timeout_s: float | None = None) -> None:
        """Until an arm's HEARTBEAT is heard; TimeoutError after ``timeout_s`` (s; default
        ``arm_wait_s``)."""
        end = time.monotonic() + (self.arm_wait_s if timeout_s is None else timeout_s)
        while self.target is None:
            if time.monotonic() > end:
                raise TimeoutError("no arm heartbeat (MAV_TYPE_GRIPPER) heard")
            self.pump(0.1)

    def wait_for_state(self, arm: str, timeout_s: float = 15.0) -> None:
        end = time.monotonic() + timeout_s
        while self.arm_state != arm:
            if time.monotonic() > end:
                raise TimeoutError(f"arm never reached {arm} (is {self.arm_state})")
            self.pump(0.1)

    def wait_for_fresh_state(self, timeout_s: float = 5.0) -> None:
        """Receive until a PC_STATE and a PC_FLAGS sent after this call arrive (the state and
        the flags now, not before).

        The mirror comes at its own pace (2 Hz by default): a fixed wait of one period can end
        just before it.
        """
        states, flags = self.states_heard, self.flags_heard
        end = time.monotonic() + timeout_s
        while self.states_heard == states or self.flags_heard == flags:
            if time.monotonic() > end:
                raise TimeoutError(f"no PC_STATE and PC_FLAGS heard in {timeout_s} s")
            self.pump(0.05)

    def command(
        self,
        name: str,
        command: int,
        params: tuple[float, ...],
        timeout_s: float = 20.0,
        target: tuple[int, int] | None = None,
    ) -> int:
        """Send COMMAND_LONG (to the arm, or ``target``) and wait for its final ACK; returns the
        MAV_RESULT (``NO_ANSWER``: none came)."""
        to = target or self.target
        assert to is not None
        p = list(params) + [0.0] * (7 - len(params))
        started = time.monotonic()
        self.log("command", name=name, params=[v if math.isfinite(v) else None for v in p])
        for confirmation in range(4):
            self.link.mav.command_long_send(*to, command, confirmation, *p)
            wait_until = time.monotonic() + self.ack_wait_s
            while time.monotonic() < wait_until and time.monotonic() - started < timeout_s:
                for msg in self.pump(0.05):
                    if msg.get_type() != "COMMAND_ACK" or msg.command != command:
                        continue
                    if (msg.get_srcSystem(), msg.get_srcComponent()) != to:
                        continue
                    result = msg.result
                    if result == 5:  # IN_PROGRESS: wait on
                        wait_until = time.monotonic() + self.ack_wait_s
                        continue
                    self.last_result_param2 = int(msg.result_param2)
                    self.log(
                        "ack",
                        name=name,
                        result=RESULT_NAMES.get(result, str(result)),
                        result_param2=self.last_result_param2,
                        seconds=round(time.monotonic() - started, 3),
                    )
                    return int(result)
        self.last_result_param2 = 0
        self.log("ack", name=name, result="NO ANSWER")
        return NO_ANSWER


def capture(gcs: GroundStation, target_level_m: tuple[float, float, float]) -> bool:
    """The capture cycle: above the target, descend, grab, lift, park, release."""
    x, y, z = target_level_m
    gcs.wait_for_arm()
    gcs.wait_for_state("PARKED")
    steps: list[tuple[str, int, tuple[float, ...]]] = [
        ("take control", MAV_CMD_PAYLOAD_CONTROL, (1.0,)),
        (
            "above the target",
            MAV_CMD_PAYLOAD_MOVE,
            (FRAME_LEVEL, MAGNET_KEEP, 0, 0, x, y, z - 0.05),
        ),
        ("descend and grab", MAV_CMD_PAYLOAD_MOVE, (FRAME_LEVEL, MAGNET_GRAB, 0, 0, x, y, z)),
        ("lift", MAV_CMD_PAYLOAD_MOVE, (FRAME_LEVEL, MAGNET_KEEP, 0, 0, x, y, z - 0.06)),
        ("park", MAV_CMD_PAYLOAD_PARK, ()),
        ("release", MAV_CMD_DO_GRIPPER, (0.0, GRIPPER_RELEASE)),
        ("give control back", MAV_CMD_PAYLOAD_CONTROL, (2.0,)),
    ]
    for name, command, params in steps:
        if gcs.command(name, command, params) != 0:
            return False
    gcs.wait_for_fresh_state()
    return True


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="python -m sitl_scripts.ground_station")
    parser.add_argument("--link", required=True, type=mavlink_url, help="pymavlink connection URL")
    parser.add_argument(
        "--target",
        type=vector3("x,y,z in metres", -2.0, 2.0),
        default="0.10,0.0,0.28",
        help="level-frame target x,y,z (m)",
    )
    parser.add_argument("--json", type=writable_file, help="write the timeline here")
    parser.add_argument(
        "--summary",
        type=writable_file,
        help="write the run here as JSON (start_unix_s, ok, timed_out, timeline); a timeout is"
        " written there too",
    )
    parser.add_argument(
        "--arm-wait-s",
        type=number(0.0, 600.0, "s", open_lo=True),
        default=GroundStation.arm_wait_s,
        help="how long to wait for the arm's heartbeat (s)",
    )
    args = parser.parse_args(argv)
    try:
        gcs = GroundStation(args.link)
    except OSError as exc:
        parser.error(f"argument --link: {args.link}: {exc.strerror or exc}")
    gcs.arm_wait_s = args.arm_wait_s
    timed_out = ""
    try:
        ok = capture(gcs, args.target)
    except TimeoutError as exc:  # no arm heard, or one that stopped answering: exit 1, no trace
        ok, timed_out = False, str(exc)
        print(f"ground station: {timed_out}", file=sys.stderr)
    for e in gcs.timeline:
        print(f"{e.t_s:8.3f}  {e.what:<11} {json.dumps(e.detail)}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump([e.__dict__ for e in gcs.timeline], f, indent=1)
    if args.summary:
        summary = {
            "start_unix_s": time.time() - (time.monotonic() - gcs.start),
            "ok": ok,
            "timed_out": timed_out,
            "timeline": [e.__dict__ for e in gcs.timeline],
        }
        with open(args.summary, "w", encoding="utf-8") as f:
            json.dump(summary, f)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
