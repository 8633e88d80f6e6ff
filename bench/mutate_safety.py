"""Mutation check of the safety rules: does a one-line bug in the safety logic fail a test?

Each mutation below replaces one exact piece of the safety code (a region face, a path check, a
tick limit, a magnet action, a timeout, a staleness gate, a checksum check) with a plausible bug.
The script copies the tracked tree once to a temporary directory, then for each mutation: applies
it, runs the test subset that covers that code, and restores the file. A mutation is *caught* when
a test fails, *survived* when every test passes. The unchanged copy must pass every subset first.

Run: ``.venv/bin/python bench/mutate_safety.py [-k NAME] [--list]``; exit 1 when one survives.
Not part of ``make test`` (it runs the subsets once per mutation: a few minutes).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Mutation:
    """Replace ``old`` (must occur exactly once in ``path``) by ``new``; ``tests`` cover it."""

    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]


CORE = ("tests/core",)
KIN = ("tests/kinematics", "tests/core/test_safety_rules.py")
BOARD = ("tests/board", "tests/fuzzing")
LINK = ("tests/board", "tests/app/test_wiring.py")
MAV = (
    "tests/mavlink/test_adapter.py",
    "tests/mavlink/test_fast_decode.py",
    "tests/mavlink/test_lean_crc.py",
    "tests/fuzzing",
)
CONTROL = ("tests/mavlink/test_component.py", "tests/mavlink/test_control_lock.py")
PEERS = ("tests/mavlink/test_udp_server.py",)
LISTS = ("tests/mavlink/test_params_protocol.py",)
GROUND = (
    "tests/clients/test_view.py",
    "tests/clients/test_retry.py",
    "tests/clients/test_teleop.py",
    "-m",
    "not slow",
)
EMU = ("tests/emulator",)
FWT = ("tests/firmware",)
SIGNING = ("tests/mavlink/test_signing_files.py",)

CTL = "payload_ctrl/core/controller.py"
SESSION = "payload_ctrl/core/session.py"
REQ = "payload_ctrl/core/requests.py"
TRACK = "payload_ctrl/core/tracking.py"
VEH = "payload_ctrl/core/vehicle.py"
REG = "payload_ctrl/kinematics/region.py"
PATH = "payload_ctrl/kinematics/path.py"
CHO = "payload_ctrl/kinematics/choice.py"
PROTO = "payload_ctrl/board/protocol.py"
FRAMING = "payload_ctrl/board/framing.py"
CONV = "payload_ctrl/board/convert.py"
FW = "mcu_emulator/firmware/model.py"
CORE_C = "firmware/core/board.c"
COMP = "payload_ctrl/mavlink/component.py"
CMDS = "payload_ctrl/mavlink/command_table.py"
LOCK = "payload_ctrl/mavlink/control.py"
IDENT = "payload_ctrl/core/identity.py"
BLINK = "payload_ctrl/board/link.py"
SIGN = "payload_ctrl/mavlink/signing.py"
UDP = "payload_ctrl/mavlink/udp_server.py"
PARAMS = "payload_ctrl/mavlink/params_protocol.py"
PROC = "payload_ctrl/app/process.py"
VIEW = "payload_ctrl/ground/view.py"
RETRY = "payload_ctrl/ground/retry.py"

MUTATIONS: list[Mutation] = [
    # ---- the planted bugs that once survived the suite
    Mutation(
        "board fault also releases the magnet",
        CTL,
        "            requests.fail(out, Refusal.BOARD_FAULT, why)\n        else:\n",
        "            requests.fail(out, Refusal.BOARD_FAULT, why)\n"
        "            session.send_magnet(MagnetAction.RELEASE, STOP_OWNER)\n        else:\n",
        CORE,
    ),
    Mutation(
        "failing an action on a board fault releases the magnet",
        REQ,
        "        if refusal is not Refusal.NONE:\n"
        "            self._counters.refusals[refusal] += 1",
        "        if refusal is not Refusal.NONE:\n"
        "            self._counters.refusals[refusal] += 1\n"
        "        if refusal is Refusal.BOARD_FAULT:\n"
        "            self._session.send_magnet(MagnetAction.RELEASE, -2)",
        CORE,
    ),
    Mutation(
        "one-box fast path skips joint 3",
        REG,
        "            and x0 <= joint3[0] <= x1\n"
        "            and y0 <= joint3[1] <= y1\n"
        "            and z0 <= joint3[2] <= z1\n",
        "",
        KIN,
    ),
    Mutation(
        "hold re-solve without its path check",
        TRACK,
        "            violation = way_violation(\n"
        "                s.arm, s.region, starts, goal, speeds=speeds, include_start=False\n"
        "            )\n",
        "            violation = None\n",
        CORE,
    ),
    Mutation(
        "a new way checked from the measured pose alone, not where the servos were turning",
        SESSION,
        "        return WayStarts.for_arm(arm, self.current_q(), turning)\n",
        "        return WayStarts.for_arm(arm, self.current_q(), ())\n",
        ("tests/core/test_way_from_a_late_status.py", "tests/core/test_way_starts.py"),
    ),
    Mutation(
        "a STATUS drops the goal it shows taken, which the servos still turn to",
        SESSION,
        "            del released[: goals[-1] if goals else shown]\n",
        "            del released[: shown + 1]\n",
        ("tests/core/test_way_starts.py",),
    ),
    Mutation(
        "the ways from the corners of where the servos may be not checked",
        PATH,
        "    if why is not None or not starts.turning:\n        return why\n",
        "    return why\n",
        ("tests/kinematics/test_where_the_servos_may_be.py",),
    ),
    Mutation(
        "a step round a face sent unchecked from where the servos may be",
        "payload_ctrl/kinematics/detour.py",
        "        if way_violation(arm, region, starts, pose, speeds=speeds, include_start=False)"
        " is None:\n",
        "        if True:\n",
        ("tests/kinematics/test_detour.py",),
    ),
    Mutation(
        "the corners checked without the margin for poses inside their box",
        PATH,
        "            margin += radius * span * span / 8.0\n",
        "            pass\n",
        ("tests/kinematics/test_where_the_servos_may_be.py",),
    ),
    Mutation(
        "the servos read at one moment, not one after another",
        "payload_ctrl/kinematics/starts.py",
        "                    t_from, t_to = max(0.0, t_from - i * most), max(0.0, t_to - i * least)"
        "\n",
        "                    pass\n",
        ("tests/kinematics/test_where_the_servos_may_be.py",),
    ),
    Mutation(
        "a goal's reach taken at its fastest only (no slower schedule)",
        "payload_ctrl/kinematics/starts.py",
        "                low = min(_moved(low, goal, near), _moved(low, goal, far))\n",
        "                low = _moved(low, goal, far)\n",
        ("tests/kinematics/test_where_the_servos_may_be.py",),
    ),
    Mutation(
        "a refused line's safe part not checked from where the servos may be",
        PATH,
        "        if way_violation(arm, region, starts, q, include_start=False) is None:\n"
        "            return q\n",
        "        return q\n",
        ("tests/core/test_way_from_a_late_status.py", "tests/kinematics"),
    ),
    Mutation(
        "a controller started while the servos turn moves at once",
        SESSION,
        "                self.turning_unknown = True\n",
        "                pass\n",
        ("tests/core/test_one_goal_in_flight.py",),
    ),
    Mutation(
        "a region with a keep-out checked by the single box's margins",
        PATH,
        "    if region.single_box_bounds is None:\n"
        "        return _many_box_violation(arm, region, starts, q_to, speeds)\n",
        "",
        ("tests/kinematics/test_where_the_servos_may_be.py",),
    ),
    Mutation(
        "a servo silent at the first STATUS taken for one standing still",
        SESSION,
        "            if any(status.moving) or not _all_answering(status):\n",
        "            if any(status.moving):\n",
        ("tests/core/test_one_goal_in_flight.py",),
    ),
    Mutation(
        "a hold re-solves while its last goal is still in flight",
        TRACK,
        "            and not self._session.arm_goal_in_flight()\n",
        "",
        ("tests/core/test_one_goal_in_flight.py",),
    ),
    Mutation(
        "servos taken as standing still while a joint still turns",
        SESSION,
        "        at_rest = _all_answering(status) and not any(status.moving)\n",
        "        at_rest = True\n",
        ("tests/core/test_way_from_a_late_status.py", "tests/core/test_way_starts.py"),
    ),
    Mutation(
        "a silent servo, its Moving bit 0, taken as at rest",
        SESSION,
        "        at_rest = _all_answering(status) and not any(status.moving)\n",
        "        at_rest = not any(status.moving)\n",
        ("tests/core/test_way_starts.py",),
    ),
    Mutation(
        "a loss forgets the goals the servos go on turning to",
        SESSION,
        "        self.goal_q = None\n        if status.last_seq != NO_SEQ:",
        "        self.goal_q = None\n        self._in_play.clear()\n"
        "        if status.last_seq != NO_SEQ:",
        ("tests/core/test_way_starts.py",),
    ),
    Mutation(
        "box face: lo z excluded",
        REG,
        "lo[1] <= p[1] <= hi[1] and lo[2] <= p[2] <= hi[2]",
        "lo[1] <= p[1] <= hi[1] and lo[2] < p[2] <= hi[2]",
        KIN,
    ),
    Mutation(
        "box face: hi x excluded in the one-box fast path",
        REG,
        "            x0 <= ee[0] <= x1\n",
        "            x0 <= ee[0] < x1\n",
        KIN,
    ),
    Mutation(
        "frame size bound 64 -> 65",
        FRAMING,
        "MAX_SIZE = 64\n",
        "MAX_SIZE = 65\n",
        BOARD,
    ),
    Mutation(
        "frame size bound > -> >= (64 refused)",
        FRAMING,
        "            if size == 0 or size > MAX_SIZE:",
        "            if size == 0 or size >= MAX_SIZE:",
        BOARD,
    ),
    # ---- region checks
    Mutation(
        "keep-out ignored for points",
        REG,
        '            if box.contains(p):\n                return f"inside keep-out box',
        '            if box.contains(p) and False:\n                return f"inside keep-out box',
        KIN,
    ),
    Mutation(
        "keep-out ignored for segments",
        REG,
        "            if box.clip_segment(p0, p1) is not None:",
        "            if box.clip_segment(p0, p1) is not None and False:",
        KIN,
    ),
    Mutation(
        "one allowed box: segment checks one end only",
        REG,
        "            if not (box.contains(p0) and box.contains(p1)):",
        "            if not box.contains(p0):",
        KIN,
    ),
    Mutation(
        "union coverage: a gap is allowed",
        REG,
        "        if t0 > reach:\n            return False",
        "        if t0 > reach + 0.5:\n            return False",
        KIN,
    ),
    Mutation(
        "pose check skips the joint-3 centre",
        REG,
        "        why = self.point_violation(joint3)\n",
        "        why = None and self.point_violation(joint3)\n",
        KIN,
    ),
    Mutation(
        "pose check skips the link joint2-joint3",
        REG,
        "        why = self.segment_violation(joint2, joint3)\n",
        "        why = None and self.segment_violation(joint2, joint3)\n",
        KIN,
    ),
    Mutation(
        "batch keep-out ignored",
        REG,
        "            inside &= t0 > t1",
        "            inside &= t0 > t1 + 2.0",
        KIN,
    ),
    Mutation(
        "batch: one box needs only the start inside",
        REG,
        "            inside = (lo_t[0] <= 0.0) & (hi_t[0] >= 1.0)",
        "            inside = lo_t[0] <= 0.0",
        KIN,
    ),
    Mutation(
        "slab: a flat segment outside the slab counts as inside",
        REG,
        "                if a < lo or a > hi:\n                    return None",
        "                if a < lo and a > hi:\n                    return None",
        KIN,
    ),
    # ---- path checks
    Mutation(
        "path fast path skips joint 3's x",
        PATH,
        "        jx - x0, x1 - jx, jy - y0, y1 - jy, jz - z0, z1 - jz,\n",
        "        x1 - jx, jy - y0, y1 - jy, jz - z0, z1 - jz,\n",
        KIN,
    ),
    Mutation(
        "path shortcut forgets how far the way sweeps",
        PATH,
        "        if _box_margin(box, _pose_points(arm, q_from)) >= sweep_rate_m(arm, travel)"
        " + margin_m:",
        "        if _box_margin(box, _pose_points(arm, q_from)) >= margin_m:",
        KIN,
    ),
    Mutation(
        "path fast path steps too far",
        PATH,
        "        s = min(1.0, s + max(margin - margin_m, max_step_m) / sweep)",
        "        s = min(1.0, s + max(4 * margin, 8 * max_step_m) / sweep)",
        KIN,
    ),
    Mutation(
        "path general sampling too coarse",
        PATH,
        "    steps = max(1, math.ceil(sweep / max_step_m)) if finite(sweep) else 1",
        "    steps = max(1, math.ceil(sweep / max_step_m / 20)) if finite(sweep) else 1",
        KIN,
    ),
    Mutation(
        "path check skips the goal",
        PATH,
        "        if s >= 1.0 or sweep == 0.0:\n            return None",
        "        if s >= 0.9 or sweep == 0.0:\n            return None",
        KIN,
    ),
    Mutation(
        "path sweep bound forgets joint 1's lever",
        PATH,
        "    return (a1 + a2 + a3, a2 + a3, a3)\n",
        "    return (a2 + a3, a2 + a3, a3)\n",
        KIN,
    ),
    Mutation(
        "a non-finite pose passes the path check",
        PATH,
        '        return f"not a finite pose: {q_from} -> {q_to}"',
        "        return None",
        KIN,
    ),
    Mutation(
        "move: the direct way is not checked",
        "payload_ctrl/core/decision.py",
        "    if direct is None:\n        return (goal,)",
        "    if True:\n        return (goal,)",
        CORE,
    ),
    Mutation(
        "park: the way home is not checked",
        REQ,
        "            if isinstance(way, str):\n"
        '                raise RefusedError(Refusal.WORK_REGION, f"park: {way}")',
        "            if isinstance(way, str):\n                way = (s.arm.park_rad,)",
        CORE,
    ),
    # ---- joint / tick limits
    Mutation(
        "choice: joint 3's travel limit not checked",
        CHO,
        "        elif not lo3 <= t3 <= hi3:",
        "        elif False:",
        KIN,
    ),
    Mutation(
        "choice: the region verdict not checked",
        CHO,
        "            if not region.pose_safe(j2, j3, ee):",
        "            if False:",
        KIN,
    ),
    Mutation(
        "batch feasibility skips the travel limits",
        CHO,
        "        ok &= (qi >= lo) & (qi <= hi)",
        "        ok &= qi >= lo",
        KIN,
    ),
    Mutation(
        "board protocol: tick 1024 accepted",
        PROTO,
        "def _triple(v: tuple[int, int, int], what: str, hi: int) -> None:",
        "def _triple(v: tuple[int, int, int], what: str, hi: int) -> None:\n    hi += 1",
        BOARD,
    ),
    Mutation(
        "firmware: the redundant travel-limit check lets one tick through",
        FW,
        "            if not lo <= goal <= hi:\n"
        "                self.flags |= StatusBits.LIMIT_REFUSED",
        "            if not lo <= goal <= hi + 1:\n"
        "                self.flags |= StatusBits.LIMIT_REFUSED",
        ("tests/firmware/test_differential.py",),  # the one test that runs the model
    ),
    Mutation(
        "firmware core: a reset during a magnet change reports the recorded state",
        CORE_C,
        "    b->magnet = b->record.changing ? PROTO_MAG_UNKNOWN : b->record.magnet;",
        "    b->magnet = b->record.magnet;",
        FWT,
    ),
    Mutation(
        "firmware core: a servo any distance short of its goal has arrived",
        CORE_C,
        "s->moving || off > b->cfg.arrive_ticks || -off > b->cfg.arrive_ticks)",
        "s->moving || off > b->cfg.arrive_ticks)",
        FWT,
    ),
    Mutation(
        "firmware core: a servo any distance past its goal has arrived",
        CORE_C,
        "s->moving || off > b->cfg.arrive_ticks || -off > b->cfg.arrive_ticks)",
        "s->moving || -off > b->cfg.arrive_ticks)",
        FWT,
    ),
    Mutation(
        "firmware model: the redundant travel-limit check removed",
        FW,
        "            if not lo <= goal <= hi:\n"
        "                self.flags |= StatusBits.LIMIT_REFUSED",
        "            if False:\n                self.flags |= StatusBits.LIMIT_REFUSED",
        ("tests/firmware/test_differential.py",),
    ),
    Mutation(
        "firmware core: an alarm Shutdown not reported",
        CORE_C,
        "        if (v->shut_down) {\n            s.flags |= PROTO_SERVO_SHUTDOWN;",
        "        if (0) {\n            s.flags |= PROTO_SERVO_SHUTDOWN;",
        FWT,
    ),
    Mutation(
        "firmware core: a magnet pulse the EPM's limiter would ignore",
        CORE_C,
        "    if (b->epm_credit < (int32_t)b->cfg.epm_credit_reserve) {\n        return;",
        "    if (0) {\n        return;",
        FWT,
    ),
    Mutation(
        "firmware core: a restarted servo left without torque",
        CORE_C,
        "(first == CHECK_FIRST && *AT(CHECK_FIRST) != 1)",
        "(first == CHECK_FIRST && 0)",
        FWT,
    ),
    Mutation(
        "firmware core: a servo set up after the park gets no goal",
        CORE_C,
        "    if (b->have_goals) {\n        p[0] = DXL_GOAL_POSITION;",
        "    if (0) {\n        p[0] = DXL_GOAL_POSITION;",
        FWT,
    ),
    Mutation(
        "firmware port: the servo bus at 48 MHz / 115200",
        "firmware/port/main.c",
        "USART_BRR(SERVO) = (sysclk_hz / 1000u * (SERVO_BAUD_REGISTER + 1u) + khz / 2u) / khz;",
        "USART_BRR(SERVO) = (sysclk_hz + 57600u) / 115200u;",
        ("tests/firmware/test_binary.py",),
    ),
    Mutation(
        "firmware port: the HSI48 waited for without a bound",
        "firmware/port/main.c",
        "    for (uint32_t i = 0; i < CLOCK_WAIT; i++) {",
        "    for (uint32_t i = 0; i < CLOCK_WAIT; i += (*reg & mask) != want ? 0u : 1u) {",
        ("tests/firmware/test_binary.py",),
    ),
    Mutation(
        "controller: an alarm Shutdown is no fault",
        SESSION,
        "    if board.flags & BoardFlags.SERVO_SHUTDOWN:\n",
        "    if False:\n",
        CORE,
    ),
    # ---- magnet actions
    Mutation(
        "stop sends a magnet release",
        CTL,
        "            session.send(board.joints_rad, self._full_speeds(), MagnetAction.KEEP",
        "            session.send(board.joints_rad, self._full_speeds(), MagnetAction.RELEASE",
        CORE,
    ),
    Mutation(
        "a hold goal carries a magnet action",
        TRACK,
        "        session.send(goal, speeds, MagnetAction.KEEP, HOLD_OWNER)",
        "        session.send(goal, speeds, MagnetAction.GRAB, HOLD_OWNER)",
        CORE,
    ),
    Mutation(
        "a partial-way goal counts as on the target for a waiting grab",
        TRACK,
        "        self.resolved_ok = on_the_way is None\n",
        "        self.resolved_ok = True\n",
        CORE,
    ),
    Mutation(
        "a move may start while the magnet is changing",
        REQ,
        "        if magnet in MAGNET_BUSY:\n"
        '            raise RefusedError(Refusal.BUSY, f"magnet is {magnet.name.lower()}")\n'
        "\n    def _require_magnet_free",
        "        if magnet in MAGNET_BUSY and False:\n"
        '            raise RefusedError(Refusal.BUSY, f"magnet is {magnet.name.lower()}")\n'
        "\n    def _require_magnet_free",
        CORE,
    ),
    Mutation(
        "the scheduler drops a pending magnet action when a goal replaces it",
        "payload_ctrl/core/scheduler.py",
        "                command = replace(command, magnet=old.magnet)",
        "                pass",
        CORE,
    ),
    # ---- a move's magnet numbers (docs/mavlink.md "Commands"): none releases what DO_GRIPPER holds
    Mutation(
        "a move's release numbered 2 again, DO_GRIPPER's hold",
        "payload_ctrl/core/events.py",
        "    RELEASE = 3\n",
        "    RELEASE = 2\n",
        CONTROL,
    ),
    Mutation(
        "a move takes DO_GRIPPER's numbers too (2 holds; KEEP is falsy, so 0 releases)",
        "payload_ctrl/mavlink/commands.py",
        "    magnet = _MAGNET_ACTION_OF.get(magnet_number)\n",
        "    magnet = _MAGNET_ACTION_OF.get(magnet_number)"
        " or _GRIPPER_ACTIONS.get(magnet_number)\n",
        CONTROL,
    ),
    # ---- the capture script judges a grab (docs/missions.md): by the mirror when no answer came,
    # a grab beside the object a failure, asked again only while the mission holds its item
    Mutation(
        "a grab with no answer judged done although the mirror shows GRAB_MISSED",
        "sitl_scripts/capture_mission.py",
        '            return self.magnet_state == "ON"'
        " and not self.flags & PayloadStatusFlags.GRAB_MISSED",
        '            return self.magnet_state == "ON"',
        ("tests/sitl/test_mission_watch.py",),
    ),
    Mutation(
        "a capture whose grab magnetised beside the object judged done",
        "sitl_scripts/capture_mission.py",
        "    if gcs.missed_at is not None:\n        raise CaptureError",
        "    if False:\n        raise CaptureError",
        ("tests/sitl/test_capture_run.py",),
    ),
    Mutation(
        "the ArduPilot script asks the grab again after the mission left its item",
        "sitl_scripts/capture_mission.py",
        "while grab and result == MAV_RESULT_FAILED and gcs.current == seq:",
        "while grab and result == MAV_RESULT_FAILED:",
        ("tests/sitl/test_capture_run.py",),
    ),
    # ---- timeouts and staleness gates
    Mutation(
        "board status never counts as lost",
        SESSION,
        "now - self.arrival_s <= self.settings.board_timeout_s:",
        "now - self.arrival_s <= 10 * self.settings.board_timeout_s:",
        CORE,
    ),
    Mutation(
        "a request's deadline is never checked",
        REQ,
        "        if request is None or now <= request.deadline_s:",
        "        if request is None or now <= request.deadline_s + 1e9:",
        CORE,
    ),
    Mutation(
        "stale attitude counts as fresh",
        VEH,
        "        if now - self.attitude_arrival_s > self.settings.attitude_stale_s:",
        "        if now - self.attitude_arrival_s > 10 * self.settings.attitude_stale_s:",
        CORE,
    ),
    Mutation(
        "stale position counts as fresh",
        VEH,
        "        if position is None or now - self.position_arrival_s > s.position_stale_s:",
        "        if position is None:",
        CORE,
    ),
    Mutation(
        "the tilt limit is not checked for a move",
        VEH,
        "tilt_refusal(estimate.tilt_rad, s.tilt_limit_rad)",
        "tilt_refusal(estimate.tilt_rad, 2 * s.tilt_limit_rad)",
        CORE,
    ),
    Mutation(
        "the tilt limit does not freeze a hold",
        TRACK,
        "        if estimate.tilt_rad > s.tilt_limit_rad:\n"
        '            self._freeze(hold, "tilt limit", out)',
        "        if estimate.tilt_rad > 2 * s.tilt_limit_rad:\n"
        '            self._freeze(hold, "tilt limit", out)',
        CORE,
    ),
    Mutation(
        "a hold is not frozen while the board parks",
        TRACK,
        "        if board.flags & BoardFlags.PARKING:\n"
        '            self._freeze(hold, "board parking", out)',
        "        if board.flags & BoardFlags.PARKING and False:\n"
        '            self._freeze(hold, "board parking", out)',
        CORE,
    ),
    Mutation(
        "an intercept outlives its target",
        TRACK,
        "        if hold.intercept and now - self.target_arrival_s > s.target_timeout_s:",
        "        if hold.intercept and now - self.target_arrival_s > 100 * s.target_timeout_s:",
        CORE,
    ),
    Mutation(
        "a silent servo (NaN joint) is not a fault",
        SESSION,
        "if board.flags & BoardFlags.SERVO_TIMEOUT"
        " or not (finite(q1) and finite(q2) and finite(q3)):",
        "if board.flags & BoardFlags.SERVO_TIMEOUT or not (finite(q1) and finite(q2)):",
        CORE,
    ),
    Mutation(
        "SERVO_TIMEOUT is not a fault",
        SESSION,
        "if board.flags & BoardFlags.SERVO_TIMEOUT"
        " or not (finite(q1) and finite(q2) and finite(q3)):",
        "if not (finite(q1) and finite(q2) and finite(q3)):",
        CORE,
    ),
    Mutation(
        "a servo error on joint 3 is not a fault",
        SESSION,
        "if e1 or e2 or e3:",
        "if e1 or e2:",
        CORE,
    ),
    Mutation(
        "a clock stepping back makes old data fresh",
        CTL,
        "        if now < self._last_now:",
        "        if now < self._last_now - 1e9:",
        CORE,
    ),
    Mutation(
        "a board reboot does not fail the running request",
        CTL,
        '            requests.fail(out, Refusal.BOARD_FAULT, "board rebooted")',
        "            pass",
        CORE,
    ),
    # ---- the control lock (docs/mavlink.md): while someone holds control only they move the arm
    Mutation(
        "the control lock does not cover the gripper",
        CMDS,
        "    {\n        MAV_CMD_DO_GRIPPER,\n        MAV_CMD_PAYLOAD_MOVE,",
        "    {\n        MAV_CMD_PAYLOAD_MOVE,",
        CONTROL,
    ),
    Mutation(
        "the control lock does not cover park",
        CMDS,
        "        MAV_CMD_PAYLOAD_HOLD,\n        MAV_CMD_PAYLOAD_PARK,\n",
        "        MAV_CMD_PAYLOAD_HOLD,\n",
        CONTROL,
    ),
    Mutation(
        "streamed targets taken from anyone",
        COMP,
        "        if self._control.refuses(source):\n"
        '            refusal, why = Refusal.NOT_IN_CONTROL, "sender not in control"',
        "        if False:\n"
        '            refusal, why = Refusal.NOT_IN_CONTROL, "sender not in control"',
        CONTROL,
    ),
    Mutation(
        "the lock tells senders apart by system id only",
        LOCK,
        "        return self.holder is not None and self.holder != source",
        "        return self.holder is not None and self.holder.sysid != source.sysid",
        CONTROL,
    ),
    Mutation(
        "control taken over without the take-over flag",
        LOCK,
        "            if self.refuses(source) and take_over != 1.0:",
        "            if self.refuses(source) and take_over != take_over:",
        CONTROL,
    ),
    # ---- who is answered (docs/mavlink.md): senders owed answers stay in the UDP peer table,
    # one host cannot fill it, each parameter download has its own place
    Mutation(
        "a kept peer expires while silent",
        UDP,
        "            if address not in self._kept:\n                stale.append(address)",
        "            stale.append(address)",
        PEERS,
    ),
    Mutation(
        "a kept peer gives its place to another kept one",
        UDP,
        "            victim = known.least_recent(self._kept)\n            if victim is None:",
        "            victim = known.least_recent({})\n            if victim is None:",
        PEERS,
    ),
    Mutation(
        "one host with many ports fills the known peers",
        UDP,
        "        if not forced and known.hosts.get(host, 0) >= self.known_per_host:",
        "        if False:",
        PEERS,
    ),
    Mutation(
        "running commands' senders are not owed answers",
        CMDS,
        "        return [record.source for record in self._by_request.values()]",
        "        return []",
        CONTROL,
    ),
    Mutation(
        "the process does not keep the owed senders answered",
        PROC,
        "            self._peers.keep(self.component.owed_answers)",
        "            pass",
        ("tests/app/test_process_params.py",),
    ),
    Mutation(
        "any list request restarts every download",
        PARAMS,
        "        streams[requester] = 0\n",
        "        streams[requester] = 0\n"
        "        for other in streams:\n"
        "            streams[other] = 0\n",
        LISTS,
    ),
    # ---- checksum checks
    Mutation(
        "board decoder: checksum not checked",
        FRAMING,
        "            if sum(buf[i : end - 1]) & 0xFF != buf[end - 1]:",
        "            if False:",
        BOARD,
    ),
    Mutation(
        "board decoder: checksum skips the start byte",
        FRAMING,
        "            if sum(buf[i : end - 1]) & 0xFF != buf[end - 1]:",
        "            if sum(buf[i + 1 : end - 1]) & 0xFF != buf[end - 1]:",
        BOARD,
    ),
    Mutation(
        "board decoder: an id this end does not take is accepted",
        FRAMING,
        "        if msg_id not in self._accept or msg_id not in MESSAGE_TYPES:",
        "        if msg_id not in MESSAGE_TYPES:",
        BOARD,
    ),
    Mutation(
        "board decoder: a short frame for its id is accepted",
        FRAMING,
        "        if len(payload) != cls.STRUCT.size:",
        "        if len(payload) < cls.STRUCT.size:",
        BOARD,
    ),
    Mutation(
        "lean MAVLink decoder: CRC not checked",
        "payload_ctrl/mavlink/lean.py",
        "        if crc(crc_extra, crc(data[start + 1 : payload_end], _CRC_INITIAL)) != (",
        "        if crc(crc_extra, crc(data[start + 1 : payload_end], _CRC_INITIAL)) == -1 != (",
        MAV,
    ),
    Mutation(
        "a magnet action held for the EPM's duty budget times out as if the magnet failed",
        REQ,
        "min(now + s.magnet_timeout_s, request.magnet_wait_until_s)\n",
        "request.deadline_s\n",
        CORE,
    ),
    Mutation(
        "a move that keeps the magnet cancels a grab waiting for the EPM's budget",
        CORE_C,
        "    if (c->magnet != PROTO_KEEP || b->pending_on_arrival) {\n",
        "    if (1) {\n",
        FWT,
    ),
    # ---- the board's identity fails closed
    Mutation(
        "servo ids compared as a set (joints swapped on the bus pass)",
        IDENT,
        "    if identity.servo_ids != servo_ids:",
        "    if set(identity.servo_ids) != set(servo_ids):",
        CORE,
    ),
    Mutation(
        "a silent servo answering again leaves the last INFO standing",
        IDENT,
        "        if not was and now:",
        "        if not was and not now:",
        CORE,
    ),
    Mutation(
        "motion before the first INFO",
        IDENT,
        "    unconfirmed: str = AWAITING_INFO\n",
        '    unconfirmed: str = ""\n',
        CORE,
    ),
    Mutation(
        "a refusal of INFO after an INFO read as an old firmware",
        IDENT,
        "        elif self.identity is not None:\n",
        "        elif False:\n",
        CORE,
    ),
    Mutation(
        "an old firmware runs unchecked without the configuration's leave",
        IDENT,
        "                if self.allow_no_info\n",
        "                if True\n",
        CORE,
    ),
    Mutation(
        "model 0 confirms a servo that answers",
        IDENT,
        "            if model == 0 and not math.isnan(q):",
        "            if model == 0 and math.isnan(q):",
        CORE,
    ),
    Mutation(
        "a refusal of INFO after an INFO stops the link asking",
        BLINK,
        "                    self._info_known = self._info_owed = self._info_seen\n",
        "                    self._info_known = self._info_owed = False\n",
        LINK,
    ),
    # ---- flight review: every difference is news (docs/replay.md "What is compared")
    Mutation(
        "replay: arm commands differing only in the magnet action are the same decision",
        "payload_ctrl/app/divergence.py",
        "    if ka[3:] != kb[3:]:\n",
        "    if ka[4:] != kb[4:]:\n",
        ("tests/app/test_replay.py",),
    ),
    # ---- who may change the signing key
    Mutation(
        "signing key: a group-writable key file is taken",
        SIGN,
        "OTHERS_WRITE = stat.S_IWGRP | stat.S_IWOTH\n",
        "OTHERS_WRITE = stat.S_IWOTH\n",
        SIGNING,
    ),
    Mutation(
        "signing key: root takes a key file of another user",
        SIGN,
        "    if owner not in (user, 0):\n",
        "    if owner not in (user, 0) and user != 0:\n",
        SIGNING,
    ),
    # ---- ground tools: one arm, our answers, STOP until answered, the level point
    Mutation(
        "the ground view binds to every gripper heard",
        VIEW,
        "            if self.target is None:\n                self.target = source  # the first",
        "            if True:\n                self.target = source  # the first",
        GROUND,
    ),
    Mutation(
        "the ground view takes another station's COMMAND_ACK",
        VIEW,
        "        if self.own is not None and to != self.own:",
        "        if self.own is not None and to == (0, 0):",
        GROUND,
    ),
    Mutation(
        "STOP given up like any other command",
        RETRY,
        "                if command != STOP:",
        "                if command != 0:",
        GROUND,
    ),
    Mutation(
        "a MOVE sent again after a STOP",
        RETRY,
        "            for key in [k for k in self._flying if k[0] == target and k[1] in MOTION]:",
        "            for key in [k for k in self._flying if k[0] == target and k == MOTION]:",
        GROUND,
    ),
    Mutation(
        "a level jog starts from the body-frame point",
        VIEW,
        "        return body_to_level(self.end_effector_m, roll, pitch)",
        "        return self.end_effector_m",
        GROUND,
    ),
    Mutation(
        "path check follows the straight line, not the servos' corners",
        PATH,
        "    for t in times[:2]:",
        "    for t in times[:0]:",
        KIN,
    ),
    Mutation(
        "path check takes speeds the servos cannot be sent",
        PATH,
        "    return max(1, round(speed_rad_s / SPEED_UNIT_RAD_S)) * SPEED_UNIT_RAD_S",
        "    return max(SPEED_UNIT_RAD_S, speed_rad_s)",
        KIN,
    ),
    Mutation(
        "path check ends at the goal, not at its goal ticks",
        PATH,
        "    way.append((last, (g1, g2, g3)))",
        "    way.append((last, q_to))",
        KIN,
    ),
    # ---- a mission ends parked: the arm parks as the vehicle descends, idle, the magnet off
    Mutation(
        "the descent park swings a load the magnet holds",
        CTL,
        "        if idle and self.magnet_state is MagnetState.OFF and not self._parked_for",
        "        if idle and not self._parked_for",
        CORE,
    ),
    Mutation(
        "the descent park ends a hold (the grab's descent over the object)",
        CTL,
        "        idle = self.arm_state is ArmState.IDLE and self._requests.request is None",
        "        idle = self.arm_state is not ArmState.PARKED and self._requests.request is None",
        CORE,
    ),
    Mutation(
        "preflight beside the service reads the board-fault bit for a servo alarm",
        "payload_ctrl/app/preflight/service.py",
        "    if flags & PayloadStatusFlags.SERVO_ERROR:",
        "    if flags & PayloadStatusFlags.BOARD_FAULT:",
        ("tests/cli/test_check.py", "-k", "judged_as_it_is"),
    ),
    Mutation(
        "a board refusal forgets only the unacked command, not its re-send on the wire queue",
        SESSION,
        "        self.forget(refusal.seq)\n",
        "        if self._unacked is not None and self._unacked.command.seq == refusal.seq:\n"
        "            self._unacked = None\n",
        ("tests/core/test_resend.py",),
    ),
    # ---- a grab on a tracked target (docs/missions.md "What the arm can and cannot know")
    Mutation(
        "a grab judged done by its estimated miss alone, its uncertainty ignored",
        "payload_ctrl/core/grab.py",
        "        return self.held and self.probability >= GRAB_CONFIDENCE\n",
        "        return self.held and self.miss_m <= GRAB_CAPTURE_RADIUS_M\n",
        ("tests/core/test_grab_judgement.py",),
    ),
    Mutation(
        "a grab judged done by the track's look, the object never seen keeping with the magnet",
        "payload_ctrl/core/grab.py",
        "        return self.held and self.probability >= GRAB_CONFIDENCE\n",
        "        return self.probability >= GRAB_CONFIDENCE\n",
        ("tests/core/test_grab_judgement.py",),
    ),
    Mutation(
        "a grab whose track was lost by the magnet's ON answered done",
        REQ,
        "        if grab is not None and grab.on_target:\n",
        "        if grab is None or grab.on_target:\n",
        ("tests/core/test_grab_judgement.py",),
    ),
    Mutation(
        "a move's grab after a miss taken: a no-op reported done",
        REQ,
        "        judged = judged_again and self._tracker.intercepting"
        " and magnet is MagnetState.ON\n",
        "        judged = True\n",
        ("tests/sitl/test_grab_while_tracking.py",),
    ),
    Mutation(
        "a grab after a miss, the magnet on, answered done unjudged",
        REQ,
        "        if req.action is MagnetAction.GRAB and self._tracker.grab_missed:\n",
        "        if False:\n",
        ("tests/sitl/test_grab_while_tracking.py",),
    ),
    Mutation(
        "a way home a joint at a time checked without the compliance clearance",
        "payload_ctrl/core/decision.py",
        "        if way_violation(arm, clear, starts, home[0], include_start=False) is None"
        " and all(\n"
        "            path_violation(arm, clear, a, b) is None for a, b in legs\n",
        "        if way_violation(arm, region, starts, home[0], include_start=False) is None"
        " and all(\n"
        "            path_violation(arm, region, a, b) is None for a, b in legs\n",
        ("tests/core/test_way_home.py",),
    ),
]


def _tracked_files() -> list[str]:
    out = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        check=True,
    ).stdout
    return [p for p in out.decode().split("\0") if p]


def _copy_tree(dest: Path) -> None:
    for rel in _tracked_files():
        src = ROOT / rel
        if not src.is_file():
            continue
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, target)


def _run_tests(tree: Path, tests: tuple[str, ...]) -> tuple[bool, float, str]:
    """(passed, seconds, last lines) of the subset run inside ``tree``."""
    env = dict(os.environ, CI="1", PYTHONDONTWRITEBYTECODE="1", PYTHONPATH=str(tree))
    started = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-3:])
    return proc.returncode == 0, time.monotonic() - started, tail


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(allow_abbrev=False, prog="bench/mutate_safety.py")
    parser.add_argument("-k", default="", help="only mutations whose name contains this")
    parser.add_argument("--list", action="store_true", help="list the mutations and exit")
    parser.add_argument(
        "--check", action="store_true", help="check that every mutation applies, and exit"
    )
    args = parser.parse_args(argv)
    chosen = [m for m in MUTATIONS if args.k in m.name]
    if args.list:
        for m in chosen:
            print(f"{m.name:<64} {m.path}")
        return 0
    for m in chosen:  # every mutation must apply to today's code, exactly once
        count = (ROOT / m.path).read_text(encoding="utf-8").count(m.old)
        if count != 1 or m.old == m.new:
            print(f"mutation {m.name!r}: its text occurs {count} times in {m.path}")
            return 2
    if args.check:
        print(f"{len(chosen)} mutations apply")
        return 0
    with tempfile.TemporaryDirectory(prefix="mutate-safety-") as tmp:
        tree = Path(tmp)
        _copy_tree(tree)
        probe = subprocess.run(
            [sys.executable, "-c", "import payload_ctrl; print(payload_ctrl.__file__)"],
            cwd=tree,
            env=dict(os.environ, PYTHONPATH=str(tree)),
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        if not probe.startswith(str(tree)):
            print(f"the copy imports payload_ctrl from {probe}, not from {tree}")
            return 2
        subsets = sorted({t for m in chosen for t in [m.tests]})
        for tests in subsets:
            ok, secs, tail = _run_tests(tree, tests)
            if not ok:
                print(f"unchanged tree fails {' '.join(tests)}:\n{tail}")
                return 2
        caught = 0
        survivors: list[str] = []
        for m in chosen:
            target = tree / m.path
            original = target.read_text(encoding="utf-8")
            target.write_text(original.replace(m.old, m.new, 1), encoding="utf-8")
            try:
                passed, secs, _ = _run_tests(tree, m.tests)
            finally:
                target.write_text(original, encoding="utf-8")
            verdict = "SURVIVED" if passed else "caught"
            if passed:
                survivors.append(m.name)
            else:
                caught += 1
            print(f"{verdict:<9} {secs:6.1f} s  {m.name}  ({m.path})", flush=True)
    total = len(chosen)
    print(f"\n{caught}/{total} mutations caught, {len(survivors)} survived")
    for name in survivors:
        print(f"  survived: {name}")
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main())
