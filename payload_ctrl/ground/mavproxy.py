"""The MAVProxy module of the arm: ``module load payload`` (after installing payload-ctrl).

MAVProxy 1.8.75 looks a module NAME up as ``MAVProxy.modules.mavproxy_NAME``, then as the plain
module ``NAME``: this package ships a top-level ``payload`` module that hands over to this one
(MAVProxy's own package cannot take modules from another distribution). Commands::

    arm move X Y Z [body|level|ned]   arm hold X Y Z [frame]   arm park   arm stop
    arm control take|release|takeover  arm status   arm target [SYS/COMP]
    arm param fetch | show [PATTERN] | set NAME VALUE
    magnet grab | magnet release

They go to one arm: the first found by its HEARTBEAT (MAV_TYPE_GRIPPER, autopilot INVALID), or
the one ``arm target SYS/COMP`` names; no ``set target_component``. Another gripper heard is
printed once (and counted on the status line); it never takes the arm's place. Commands are sent
again until answered (:mod:`payload_ctrl.ground.retry`: a command left unanswered prints that it
timed out; STOP is sent until it is answered). MAVProxy's own ``arm`` (vehicle arming: ``arm
throttle``, ``arm list`` ...) keeps working: words that are not the arm's go on to it. Loading
also teaches the running MAVProxy the dialect, so PAYLOAD_ARM_STATUS decodes (not
UNKNOWN_54101) and ``long MAV_CMD_PAYLOAD_PARK`` or ``long PAYLOAD_PARK`` work. Every answer
prints with its reason; the console shows a status line.
"""

from __future__ import annotations

import fnmatch
import struct
import time
from typing import Any

from MAVProxy.modules.lib import mp_module
from pymavlink import mavutil

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.config.params import value_refusal
from payload_ctrl.ground.retry import CommandRetry, Send
from payload_ctrl.ground.view import (
    COMMAND_NAMES,
    ArmView,
    address_text,
    command_args,
    parse_address,
)
from payload_ctrl.mavlink.ids import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_CMD_REQUEST_MESSAGE,
    MSG_ID_AUTOPILOT_VERSION,
)
from payload_ctrl.mavlink.ids import MAV_PARAM_TYPE_INT32 as INT32
from payload_ctrl.mavlink.ids import MAV_PARAM_TYPE_REAL32 as REAL32
from payload_ctrl.mavlink.ids import MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST as CAP_C_CAST

ARM_WORDS = ("move", "hold", "park", "stop", "control", "status", "param", "target")
C_CAST_EXACT = 2**24
"""Integers a float32 carries exactly (C-cast INT32 parameters): up to this in magnitude."""


def param_wire_value(text: str, ptype: int, bytewise: bool) -> float:
    """PARAM_SET's float field for the value ``text`` of a parameter of MAV_PARAM_TYPE ``ptype``
    (an INT32's bytes when ``bytewise``, else its value); ValueError saying why it cannot go:
    the arm's own checks (:func:`payload_ctrl.config.params.value_refusal`), and for a C-cast
    INT32 a value a float32 cannot carry exactly."""
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{text!r} is not a number") from None
    why = value_refusal(value, ptype)
    if why:
        raise ValueError(why)
    if ptype != INT32:
        return value
    if bytewise:
        (wire,) = struct.unpack("<f", struct.pack("<i", int(value)))
        return float(wire)
    if abs(value) > C_CAST_EXACT:
        raise ValueError(f"{int(value)}: a C-cast INT32 carries up to {C_CAST_EXACT} exactly")
    return value


def register_dialect(module: Any) -> int:
    """Teach a pymavlink dialect module (``mavutil.mavlink``) the payload-ctrl dialect's
    messages, commands and enums that it lacks; how many messages were added."""
    added = 0
    for msg_id, cls in dialect.mavlink_map.items():
        if msg_id not in module.mavlink_map:
            module.mavlink_map[msg_id] = cls
            added += 1
    for name in dir(dialect):
        ours = name.startswith(("MAV_CMD_PAYLOAD_", "PAYLOAD_", "MAVLINK_MSG_ID_PAYLOAD_"))
        if ours and not hasattr(module, name):
            setattr(module, name, getattr(dialect, name))
    for enum, entries in dialect.enums.items():
        known = module.enums.setdefault(enum, {})
        for value, entry in entries.items():
            known.setdefault(value, entry)
    return added


class PayloadModule(mp_module.MPModule):  # type: ignore[misc]
    """``arm ...`` and ``magnet ...`` commands, the arm's parameters and a status line."""

    def __init__(self, mpstate: Any) -> None:
        # multi_vehicle: MAVProxy hands other components' HEARTBEATs only to such modules
        super().__init__(mpstate, "payload", "payload-ctrl arm", public=True, multi_vehicle=True)
        register_dialect(mavutil.mavlink)
        self.view = ArmView()
        self.retry = CommandRetry()
        self.params: dict[str, tuple[float, int]] = {}
        self.param_count = 0
        self.capabilities: int | None = None
        self.autopilots: dict[int, int] = {}
        self._asked_version = False
        self._setting: set[str] = set()
        """Parameters set and not answered yet (their PARAM_VALUE is printed)."""
        self._last_line = ""
        previous = mpstate.command_map.get("arm")
        self._vehicle_arm = previous[0] if previous else None
        self.add_command(
            "arm",
            self.cmd_arm,
            "payload-ctrl arm (vehicle arming words go on to MAVProxy's arm)",
            ["move", "hold", "park", "stop", "control <take|release|takeover>", "status",
             "param <fetch|show|set>", "target"],
        )  # fmt: skip
        self.add_command("magnet", self.cmd_magnet, "payload-ctrl magnet", ["grab", "release"])

    def unload(self) -> None:
        self.remove_command("magnet")
        self.remove_command("arm")
        if self._vehicle_arm is not None:
            self.add_command("arm", self._vehicle_arm, "arm motors")

    # ------------------------------------------------------------ commands

    def cmd_arm(self, args: list[str]) -> None:
        if not args or args[0] not in ARM_WORDS:
            if self._vehicle_arm is not None:
                self._vehicle_arm(args)
                return
            print(
                "usage: arm move|hold X Y Z [frame] | park | stop | control ... | status | param"
                " | target [SYS/COMP]"
            )
            return
        word, rest = args[0], args[1:]
        if word == "status":
            self.print_status()
        elif word == "target":
            self.cmd_target(rest)
        elif word == "param":
            self.cmd_param(rest)
        else:
            self.send_action(word, rest)

    def cmd_magnet(self, args: list[str]) -> None:
        if len(args) != 1 or args[0] not in ("grab", "release"):
            print("usage: magnet grab|release")
            return
        self.send_action(args[0], [])

    def send_action(self, action: str, args: list[str]) -> None:
        try:
            command, params = command_args(action, *args)
        except ValueError as exc:
            print(f"payload: {exc}")
            return
        target = self.view.target
        if target is None:
            print("payload: no arm heard yet (no MAV_TYPE_GRIPPER heartbeat)")
            return
        self._send(self.retry.send(time.monotonic(), target, command, params))

    def _send(self, send: Send) -> None:
        self.master.mav.command_long_send(
            *send.target, send.command, send.confirmation, *send.params
        )

    def idle_task(self) -> None:
        """Commands due again (MAVProxy calls this at several hundred Hz)."""
        now = time.monotonic()
        if now < self.retry.next_due_s:
            return
        sends, lapses = self.retry.due(now)
        for send in sends:
            self._send(send)
        for lapse in lapses:
            print(f"payload: {lapse}")

    def cmd_target(self, args: list[str]) -> None:
        """``arm target``: the arm bound and the other grippers; ``arm target SYS/COMP``: bind."""
        if len(args) > 1:
            print("usage: arm target [SYS/COMP]")
            return
        if not args:
            print(f"payload: arm {address_text(self.view.target)}")
            if self.view.others:
                print(f"payload: other grippers heard, ignored: {self.view.others_text()}")
            return
        try:
            target = parse_address(args[0])
        except ValueError as exc:
            print(f"payload: {exc}")
            return
        old = self.view
        if old.target == target:
            print(f"payload: arm {address_text(target)}")
            return
        others = {a: n for a, n in old.others.items() if a != target}
        if old.target is not None:
            others[old.target] = old.heartbeats
            for send in self.retry.forget(old.target):
                name = COMMAND_NAMES.get(send.command, str(send.command))
                print(f"payload: {name} to {address_text(old.target)}: no longer sent")
        self.view = ArmView(target=target, others=others)
        self.capabilities = None
        self._asked_version = False
        self.params.clear()
        self.param_count = 0
        print(f"payload: arm {address_text(target)}")

    def print_status(self) -> None:
        v = self.view
        print(f"payload: {v.status_line(time.monotonic())}")
        if v.target is not None:
            print(
                f"payload: arm at {address_text(v.target)}, refusal {v.last_refusal}, "
                f"state from {v.status_source}"
            )
        if v.others:
            print(f"payload: other grippers heard, ignored: {v.others_text()}")
        joints = ", ".join(f"{j:.3f}" for j in v.joints_rad)
        ee = ", ".join(f"{p:.3f}" for p in v.end_effector_m)
        print(f"payload: joints [{joints}] rad, end effector [{ee}] m (BODY_FRD)")
        if v.last_reason:
            print(f"payload: last reason: {v.last_reason}")

    # ------------------------------------------------------------ parameters

    def bytewise(self) -> bool:
        """The arm's integer encoding: its AUTOPILOT_VERSION says; else its system's autopilot
        decides (C-cast for ArduPilot), as the component itself does."""
        if self.capabilities is not None:
            return not self.capabilities & CAP_C_CAST
        sysid = self.view.target[0] if self.view.target else 0
        return self.autopilots.get(sysid) != MAV_AUTOPILOT_ARDUPILOTMEGA

    def cmd_param(self, args: list[str]) -> None:
        target = self.view.target
        if target is None:
            print("payload: no arm heard yet")
            return
        if args[:1] == ["fetch"]:
            self.master.mav.param_request_list_send(*target)
            print("payload: fetching the arm's parameters")
        elif args[:1] == ["show"]:
            pattern = args[1].upper() if len(args) > 1 else "*"
            for name in sorted(self.params):
                if fnmatch.fnmatch(name, pattern):
                    print(f"{name:16} {_show(*self.params[name])}")
            print(f"payload: {len(self.params)}/{self.param_count} parameters")
        elif args[:1] == ["set"] and len(args) == 3:
            name = args[1].upper()
            known = self.params.get(name)
            ptype = REAL32 if known is None or known[1] == REAL32 else INT32  # as the arm sends
            try:
                wire = param_wire_value(args[2], ptype, self.bytewise())
            except ValueError as exc:
                print(f"payload: {name}: {exc}: nothing sent")
                return
            self._setting.add(name)
            self.master.mav.param_set_send(target[0], target[1], name.encode(), wire, ptype)
        else:
            print("usage: arm param fetch | show [PATTERN] | set NAME VALUE")

    def _param_value(self, m: Any) -> None:
        value = m.param_value
        if m.param_type == INT32 and self.bytewise():
            (value,) = struct.unpack("<i", struct.pack("<f", value))
        name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
        changed = name in self.params and self.params[name][0] != value
        self.params[name] = (float(value), m.param_type)
        self.param_count = m.param_count
        if changed or name in self._setting:
            self._setting.discard(name)
            print(f"payload: {name} = {_show(float(value), m.param_type)}")
        elif len(self.params) == self.param_count and m.param_index == m.param_count - 1:
            print(f"payload: {self.param_count} parameters received")

    # ------------------------------------------------------------ messages

    def _worth_printing(self, m: Any) -> bool:
        """Answers to our commands, and the arm's texts MAVProxy itself does not print."""
        if m.get_type() == "COMMAND_ACK":
            return bool(m.command != MAV_CMD_REQUEST_MESSAGE)
        return not self._shown_by_mavproxy(m)

    def _shown_by_mavproxy(self, m: Any) -> bool:
        """MAVProxy prints texts of its primary vehicle only (the autopilot, once heard)."""
        link = self.module("link")
        return link is not None and _primary(link, m)

    def mavlink_packet(self, m: Any) -> None:
        kind = m.get_type()
        if kind == "HEARTBEAT" and m.get_srcComponent() == 1:
            self.autopilots[m.get_srcSystem()] = m.autopilot
        now = time.monotonic()
        self.view.own = (self.master.mav.srcSystem, self.master.mav.srcComponent)
        heard = self.view.absorb(now, m)
        line = heard.line
        target = self.view.target
        if target is None or (m.get_srcSystem(), m.get_srcComponent()) != target:
            if line is not None:  # another gripper, heard for the first time
                print(f"payload: {line}")
            return
        if heard.answer is not None:
            self.retry.answered(now, target, heard.answer.command, heard.answer.result)
        if not self._asked_version:
            self._asked_version = True
            self.master.mav.command_long_send(
                target[0], target[1], MAV_CMD_REQUEST_MESSAGE, 0, MSG_ID_AUTOPILOT_VERSION,
                0, 0, 0, 0, 0, 0,
            )  # fmt: skip
        if kind == "AUTOPILOT_VERSION":
            self.capabilities = m.capabilities
        elif kind == "PARAM_VALUE":
            self._param_value(m)
        elif kind == "PARAM_ERROR":
            name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
            why = mavutil.mavlink.enums["MAV_PARAM_ERROR"].get(m.error)
            self._setting.discard(name)
            print(f"payload: {name}: {why.name if why else m.error}")
        elif line is not None and self._worth_printing(m):
            print(f"payload: {line}")
        status = self.view.status_line(time.monotonic())
        if status != self._last_line:
            self._last_line = status
            self.console.set_status("Payload", status, row=4)


def _primary(link: Any, m: Any) -> bool:
    check = getattr(link, "message_is_from_primary_vehicle", None)
    return bool(check(m)) if check is not None else True


def _show(value: float, ptype: int) -> str:
    return str(int(value)) if ptype == INT32 else f"{value:.6g}"


def init(mpstate: Any) -> PayloadModule:
    """MAVProxy's entry point."""
    return PayloadModule(mpstate)
