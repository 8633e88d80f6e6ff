"""Reading command parameters: COMMAND_LONG / COMMAND_INT envelopes -> core requests or a verdict.

Pure functions; the COMMAND protocol's state (retries, ACKs, control) is the component's.
Unset parameters may come as 0 or NaN (MAVSDK sends NaN): each reader says what unset means.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from payload_ctrl.core.events import MagnetAction, MagnetRequest, MoveRequest, Refusal, TargetFrame
from payload_ctrl.mavlink.ids import (
    FRAME_BY_NUMBER,
    GRIPPER_ACTION_GRAB,
    GRIPPER_ACTION_HOLD,
    GRIPPER_ACTION_RELEASE,
    MavResult,
)
from payload_ctrl.mavlink.messages import CommandEnvelope, MavlinkOut

INT32_UNSET = 0x7FFFFFFF
"""COMMAND_INT x / y value meaning "not set"."""
COMMAND_INT_SCALE = 1e-4
"""COMMAND_INT local x / y are metres * 1e4."""
_GRIPPER_ACTIONS = {
    float(GRIPPER_ACTION_RELEASE): MagnetAction.RELEASE,
    float(GRIPPER_ACTION_GRAB): MagnetAction.GRAB,
    float(GRIPPER_ACTION_HOLD): MagnetAction.KEEP,
}
"""DO_GRIPPER's action -> ours (hold: keep the magnet as it is)."""


@dataclass(frozen=True, slots=True)
class CommandVerdict:
    """An immediate answer to a command, without a core request."""

    result: MavResult
    refusal: Refusal = Refusal.NONE
    text: str = ""
    """Why, for a STATUSTEXT (empty: none)."""
    follow: tuple[MavlinkOut, ...] = ()
    """Messages sent right after the ACK (MAV_CMD_REQUEST_MESSAGE's answer)."""


_MAGNET_ACTION_OF = {float(action): action for action in MagnetAction}
"""A move's param 2 (0 keep, 1 grab, 3 release) -> its magnet action. 2 is none: it is
GRIPPER_ACTION_HOLD's number, and whoever sends it meaning hold must not drop the load."""
_MAGNET_ACTIONS_TEXT = ", ".join(f"{a.name.lower()} {a.value}" for a in MagnetAction)
"""What a refused magnet action's text offers instead: "keep 0, grab 1, release 3"."""


def identity(params: tuple[float, ...]) -> tuple[float, ...]:
    """Command parameters comparable for retries: NaN (an unset parameter) becomes 0.

    Unset may come as NaN or 0 and every reader here takes both alike; MAVSDK even switches from
    NaN to 0 between two sends of one command once it has heard an ArduPilot heartbeat.
    """
    if not math.isnan(sum(params)):  # no NaN among them (the common case: nothing to map)
        return params
    return tuple(0.0 if math.isnan(p) else p for p in params)


def read_move(env: CommandEnvelope, request_id: int, *, hold: bool) -> MoveRequest | CommandVerdict:
    """MAV_CMD_PAYLOAD_MOVE / HOLD: frame (unset: BODY_FRD), magnet action (unset: keep), x y z."""
    p = env.params
    frame: TargetFrame | None
    if env.frame is None:
        frame_number = p[0]
        if math.isnan(frame_number) or frame_number == 0.0:
            frame = TargetFrame.BODY_FRD
        else:
            whole = frame_number.is_integer()
            frame = FRAME_BY_NUMBER.get(int(frame_number)) if whole else None
        x, y = p[4], p[5]
    else:
        frame_number = float(env.frame)
        frame = FRAME_BY_NUMBER.get(env.frame)
        x = math.nan if p[4] == INT32_UNSET else p[4] * COMMAND_INT_SCALE
        y = math.nan if p[5] == INT32_UNSET else p[5] * COMMAND_INT_SCALE
    z = p[6]
    if frame is None:
        return CommandVerdict(
            MavResult.DENIED, Refusal.UNKNOWN_FRAME, f"unknown frame {frame_number:g}"
        )
    for axis, value in (("x", x), ("y", y), ("z", z)):
        if not math.isfinite(value):
            return CommandVerdict(MavResult.DENIED, Refusal.NOT_FINITE, f"{axis} is {value}")
    magnet_number = 0.0 if math.isnan(p[1]) else p[1]
    magnet = _MAGNET_ACTION_OF.get(magnet_number)
    if magnet is None:
        gripper_hold = magnet_number == GRIPPER_ACTION_HOLD
        note = " (GRIPPER_ACTION_HOLD's number)" if gripper_hold else ""
        why = f"magnet action {magnet_number:g}{note}: {_MAGNET_ACTIONS_TEXT}"
        return CommandVerdict(MavResult.DENIED, Refusal.OUT_OF_RANGE, why)
    return MoveRequest(request_id, env.source, frame, (x, y, z), magnet, hold)


def gripper_is_us(gripper: float, compid: int, instance: int | None) -> bool:
    """Whether MAV_CMD_DO_GRIPPER's gripper id (param 1) names us: 0 / unset, our compid, our
    configured instance."""
    if math.isnan(gripper):
        return True
    return gripper in (0.0, float(compid)) or (instance is not None and gripper == instance)


def read_gripper(
    env: CommandEnvelope, request_id: int, compid: int, instance: int | None
) -> MagnetRequest | CommandVerdict:
    """MAV_CMD_DO_GRIPPER: gripper id, action (required: unset is refused, 0 means release)."""
    if not gripper_is_us(env.params[0], compid, instance):
        return CommandVerdict(
            MavResult.DENIED, Refusal.OUT_OF_RANGE, f"no gripper {env.params[0]:g}"
        )
    action = env.params[1]
    if math.isnan(action):
        return CommandVerdict(MavResult.DENIED, Refusal.NOT_FINITE, "action is nan")
    magnet = _GRIPPER_ACTIONS.get(action)
    if magnet is None:
        return CommandVerdict(MavResult.DENIED, Refusal.OUT_OF_RANGE, f"action {action:g}")
    return MagnetRequest(request_id, env.source, magnet)
