"""A capture mission recorded in simulated time (seeded, about a second to make): what a review
page must show of a mission flight.

A PX4 autopilot (1/1: HEARTBEAT with its mode, AUTOPILOT_VERSION, MISSION_CURRENT, STATUSTEXT,
ATTITUDE at 50 Hz) flies the mission's items; a vision node (1/191) streams the object as
PAYLOAD_ARM_TARGET in the level frame, first out of the arm's reach (streamed refusals, which
no COMMAND_ACK answers: the arm's counters are the only record of them), then below the
vehicle; the navigator's DO_GRIPPER grabs it (sent twice: the second a re-send, confirmation
1) and releases it later; the ground station asks the autopilot for a mode (answered by the
autopilot: made here) and sends one command nobody answers. The arm is the project's process on
the emulated board, recording as it does live.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.players import EmulatedBoardPort, MavlinkPlayer
from sitl_scripts.ground_station import MAV_CMD_DO_GRIPPER
from sitl_scripts.sim_flight import START_UNIX_S, run_recorded

DURATION_S = 24.0
PX4 = 12  # MAV_AUTOPILOT_PX4
QUADROTOR = 2
ARMED_CUSTOM = 128 | 1
PX4_MODES = {"POSCTL": 0x00030000, "TAKEOFF": 0x02040000, "MISSION": 0x04040000,
             "LAND": 0x06040000}  # fmt: skip
"""PX4's custom_mode: main mode in byte 2, sub mode in byte 3 (px4_custom_mode.h)."""
MODES = ((0.0, "POSCTL", False), (2.0, "TAKEOFF", True), (4.0, "MISSION", True),
         (20.0, "LAND", True))  # fmt: skip
ITEMS = ((0.0, 0), (4.0, 1), (6.0, 2), (8.0, 3), (16.0, 4), (20.0, 5))
"""(s, MISSION_CURRENT seq) of the mission's 6 items."""
FAR = (1.5, 0.0, 0.3)
"""Out of reach (m, level frame): the first 2 s of the stream."""
OBJECT = (0.10, 0.0, 0.25)
STREAM = (6.0, 14.0)
"""When the vision node streams (s)."""
GRAB_S, RELEASE_S = 10.0, 17.0
SET_MODE_S, UNANSWERED_S = 1.0, 3.0
FIRMWARE = (1 << 24) | (14 << 16) | (3 << 8) | 255
"""PX4 1.14.3, an official release (AUTOPILOT_VERSION.flight_sw_version)."""
MISSION_TEXT = "Executing mission"


def _vehicle_time_ms(t: float) -> int:
    return int(t * 1000) + 5000


def inputs() -> Iterator[tuple[float, bytes]]:
    """Every packet the arm hears, by time (Unix s)."""
    ap = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    vision = dialect.MAVLink(None, srcSystem=1, srcComponent=191)
    gcs = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    mode_at = lambda t: next(m for m in reversed(MODES) if m[0] <= t)  # noqa: E731
    item_at = lambda t: next(i for i in reversed(ITEMS) if i[0] <= t)[1]  # noqa: E731
    for k in range(int(DURATION_S * 50)):
        t = k / 50
        now = START_UNIX_S + t
        out: list[tuple[float, Any, Any]] = []  # (time, sender, message)
        if k % 50 == 0:
            _, mode, armed = mode_at(t)
            base = ARMED_CUSTOM if armed else 1
            out.append((now, ap, dialect.MAVLink_heartbeat_message(QUADROTOR, PX4, base,
                                                               PX4_MODES[mode], 4, 3)))  # fmt: skip
            out.append((now, ap, dialect.MAVLink_mission_current_message(item_at(t), len(ITEMS))))
        if k == 25:
            out.append((now, ap, dialect.MAVLink_autopilot_version_message(
                0, FIRMWARE, 0, 0, 0, [0x1A, 0x2B, 0x3C, 0x4D, 0, 0, 0, 0], [0] * 8, [0] * 8,
                0, 0, 0x1234)))  # fmt: skip
        if t == 4.0:
            out.append((now, ap, dialect.MAVLink_statustext_message(6, MISSION_TEXT.encode())))
        sway = math.radians(2.0) * math.sin(0.7 * t)
        out.append((now, ap, dialect.MAVLink_attitude_message(_vehicle_time_ms(t), sway, 0.0, 0.0,
                                                          0.0, 0.0, 0.0)))  # fmt: skip
        if STREAM[0] <= t < STREAM[1] and k % 2 == 0:
            x, y, z = FAR if t < STREAM[0] + 2.0 else OBJECT
            target = dialect.MAVLink_payload_arm_target_message(
                _vehicle_time_ms(t), 1, 50, 20, x, y, z, math.nan, math.nan, math.nan
            )
            out.append((now + 0.002, vision, target))
        for at, confirmation in ((GRAB_S, 0), (GRAB_S + 0.5, 1)):
            if t == at:
                out.append((now + 0.003, ap, dialect.MAVLink_command_long_message(
                    1, 50, MAV_CMD_DO_GRIPPER, confirmation, 1, 1, 0, 0, 0, 0, 0)))  # fmt: skip
        if t == RELEASE_S:
            out.append((now + 0.003, ap, dialect.MAVLink_command_long_message(
                1, 50, MAV_CMD_DO_GRIPPER, 0, 1, 0, 0, 0, 0, 0, 0)))  # fmt: skip
        if t == SET_MODE_S:  # the ground station to the autopilot, and its answer
            out.append((now, gcs, dialect.MAVLink_command_long_message(1, 1, 176, 0, 1,
                        PX4_MODES["MISSION"] >> 16 & 0xFF, 4, 0, 0, 0, 0)))  # fmt: skip
            out.append(
                (now + 0.02, ap, dialect.MAVLink_command_ack_message(176, 0, 0, 0, 255, 190))
            )
        if t == UNANSWERED_S:
            out.append((now, gcs, dialect.MAVLink_command_long_message(1, 1, 520, 0, 1, 0, 0, 0, 0,
                                                                  0, 0)))  # fmt: skip
        for at, sender, msg in out:
            yield at, bytes(msg.pack(sender))


def record_mission(stem: Path) -> Path:
    """Record the mission at ``stem`` (.tlog, .board); returns stem."""
    packets = sorted(inputs(), key=lambda p: p[0])
    return run_recorded(stem, MavlinkPlayer(iter(packets)), EmulatedBoardPort(), START_UNIX_S,
                        DURATION_S)  # fmt: skip
