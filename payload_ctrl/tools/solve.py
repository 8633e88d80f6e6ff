"""``payload-ctrl solve``: inverse kinematics and the solution choice for one target or a stream.

Exit status: 0 a solution was chosen (for ``--stdin``: for every line), 1 no valid solution
(for some line), 2 bad input (a one-line reason on stderr).
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from typing import Any, TextIO

from payload_ctrl.app.wiring import controller_settings
from payload_ctrl.config import Config, default_config
from payload_ctrl.core.decision import Check, MoveDecision, decide_move, tilt_refusal
from payload_ctrl.core.events import Refusal
from payload_ctrl.core.settings import ControllerSettings
from payload_ctrl.errors import InvalidInputError
from payload_ctrl.kinematics import Frame, gravity_in_arm
from payload_ctrl.kinematics.frames import level_to_arm
from payload_ctrl.kinematics.starts import WayStarts
from payload_ctrl.tools.args import EXIT_BAD_INPUT, finite_float, number, vector3
from payload_ctrl.vectors import Vec3

EXIT_CHOSEN = 0
EXIT_NO_SOLUTION = 1


@dataclass(frozen=True, slots=True)
class SolveContext:
    """What a solve needs besides the target: the controller's settings (arm, region, mount,
    tilt limit, ground-angle tie)."""

    settings: ControllerSettings


@dataclass(frozen=True, slots=True)
class Solved:
    """A solve's outcome: the target in the arm frame and the controller's decision for it."""

    target_m: Vec3
    decision: MoveDecision


def context_of(config: Config) -> SolveContext:
    """The solve context of a configuration: the settings the running controller would have."""
    return SolveContext(controller_settings(config))


def default_context() -> SolveContext:
    """The defaults: the thesis arm, the SPEC work region, no mount offset or rotation."""
    return context_of(default_config())


def parse_number(text: str, what: str) -> float:
    """A finite float from text, else InvalidInputError naming ``what``."""
    try:
        return finite_float(text)
    except ValueError as exc:
        raise InvalidInputError(f"{what}: {exc}") from None


def pose_from_deg(ctx: SolveContext, pose_deg: Vec3) -> Vec3:
    """``--from`` T1,T2,T3 (deg) in radians; InvalidInputError for a pose the arm cannot be in
    (a joint outside its effective travel)."""
    q = (math.radians(pose_deg[0]), math.radians(pose_deg[1]), math.radians(pose_deg[2]))
    for i, (value, (lo, hi)) in enumerate(zip(q, ctx.settings.arm.limits, strict=True), 1):
        if not lo - 1e-9 <= value <= hi + 1e-9:
            raise InvalidInputError(
                f"--from: joint {i} at {pose_deg[i - 1]:g} deg is outside its travel"
                f" [{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg"
            )
    return q


def solve_one(
    ctx: SolveContext,
    target: Vec3,
    frame: Frame,
    roll_rad: float,
    pitch_rad: float,
    last_q: Vec3 | None,
) -> Solved:
    """The controller's decision for a target of ``frame``, the arm at ``last_q`` (park if None)
    and the vehicle at ``roll_rad``, ``pitch_rad``: tilt, choice and way, as a live move."""
    if abs(roll_rad) >= math.pi / 2 or abs(pitch_rad) >= math.pi / 2:
        raise InvalidInputError("roll and pitch must be within +-90 deg")
    s = ctx.settings
    arm_target = (
        level_to_arm(target, roll_rad, pitch_rad, s.mount) if frame is Frame.LEVEL else target
    )
    tilt = math.acos(max(-1.0, min(1.0, math.cos(roll_rad) * math.cos(pitch_rad))))
    why = tilt_refusal(tilt, s.tilt_limit_rad)
    if why is not None:
        return Solved(arm_target, MoveDecision(None, (), Refusal.TILT_LIMIT, Check.TILT, why))
    gravity = gravity_in_arm(roll_rad, pitch_rad, s.mount)
    start = s.arm.park_rad if last_q is None else last_q
    starts = WayStarts(start)
    decision = decide_move(s.arm, s.region, arm_target, gravity, start, starts, s.phi_tie_rad)
    return Solved(arm_target, decision)


def solved_to_json(solved: Solved, frame: Frame, given: Vec3) -> dict[str, Any]:
    """The ``--json`` document of one solve (SI units)."""
    d = solved.decision
    candidates = d.choice.candidates if d.choice is not None else ()
    return {
        "target_m": list(solved.target_m),
        "frame": frame.value,
        "given_m": list(given),
        "candidates": [
            {
                "joints_rad": list(c.q),
                "branch": c.branch,
                "valid": c.valid,
                "verdict": c.verdict.value,
                "reason": c.reason,
                "phi_rad": c.phi_rad,
                "phi_c_rad": c.phi_c_rad,
                "travel_s": c.travel_s,
                "ee_m": list(c.ee_m),
            }
            for c in candidates
        ],
        "chosen": d.choice.chosen if d.accepted and d.choice is not None else None,
        "accepted": d.accepted,
        "check": d.check.value,
        "refusal": d.refusal.name,
        "reason": d.reason if not d.accepted else "",
        "waypoints_rad": [list(q) for q in d.waypoints],
    }


def format_table(solved: Solved) -> str:
    """Candidates in degrees with their verdicts, then the decision, for people."""
    x, y, z = solved.target_m
    d = solved.decision
    candidates = d.choice.candidates if d.choice is not None else ()
    lines = [f"target (arm base frame): x={x:.4f} y={y:.4f} z={z:.4f} m"]
    if candidates:
        lines.append(
            f"{'#':>2} {'branch':<6} {'t1':>8} {'t2':>8} {'t3':>8} {'phi':>8} {'phi_c':>7}"
            f" {'travel':>7}  verdict: reason"
        )
        lines.append(
            f"{'':>2} {'':<6} {'deg':>8} {'deg':>8} {'deg':>8} {'deg':>8} {'deg':>7} {'s':>7}"
        )
    for i, c in enumerate(candidates):
        t1, t2, t3 = (math.degrees(v) for v in c.q)
        lines.append(
            f"{i:>2} {c.branch:<6} {t1:8.3f} {t2:8.3f} {t3:8.3f} {math.degrees(c.phi_rad):8.3f}"
            f" {math.degrees(c.phi_c_rad):7.3f} {c.travel_s:7.3f}  {c.verdict.value}: {c.reason}"
        )
    if not d.accepted:
        lines.append(f"refused by the {d.check.value} check: {d.reason}; the arm keeps its pose")
    else:
        assert d.choice is not None and d.choice.chosen is not None
        way = " via the parking pose" if len(d.waypoints) > 1 else ""
        lines.append(f"chosen: {d.choice.chosen} ({candidates[d.choice.chosen].branch}){way}")
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``solve`` sub-command's options."""
    finite = number()
    tilt = number(-90.0, 90.0, "deg", open_lo=True, open_hi=True)
    parser.add_argument("x", nargs="?", type=finite, help="target X (m, forward)")
    parser.add_argument("y", nargs="?", type=finite, help="target Y (m, right)")
    parser.add_argument("z", nargs="?", type=finite, help="target Z (m, down)")
    parser.add_argument("--mm", action="store_true", help="X Y Z are millimetres")
    parser.add_argument(
        "--frame",
        default=Frame.BODY.value,
        choices=[f.value for f in Frame],
        help="body (arm base frame) or level",
    )
    parser.add_argument("--roll", type=tilt, default=0.0, help="vehicle roll (deg)")
    parser.add_argument("--pitch", type=tilt, default=0.0, help="vehicle pitch (deg)")
    parser.add_argument(
        "--from",
        dest="from_pose",
        type=vector3("T1,T2,T3 in degrees"),
        help="last pose T1,T2,T3 (deg); default park",
    )
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    parser.add_argument(
        "--stdin", action="store_true", help="read 'x y z [roll_deg pitch_deg]' lines, JSON out"
    )


def run(args: argparse.Namespace, ctx: SolveContext, stdin: TextIO, stdout: TextIO) -> int:
    """Run ``solve``; raises InvalidInputError on bad arguments."""
    frame = Frame(args.frame)
    scale = 0.001 if args.mm else 1.0
    roll = math.radians(args.roll)
    pitch = math.radians(args.pitch)
    last_q = pose_from_deg(ctx, args.from_pose) if args.from_pose else None
    if args.stdin:
        if args.x is not None:
            raise InvalidInputError("--stdin takes no X Y Z arguments")
        return run_stream(ctx, frame, scale, roll, pitch, last_q, stdin, stdout)
    if args.z is None:
        raise InvalidInputError("solve needs X Y Z (or --stdin)")
    given = (args.x * scale, args.y * scale, args.z * scale)
    solved = solve_one(ctx, given, frame, roll, pitch, last_q)
    if args.json:
        stdout.write(json.dumps(solved_to_json(solved, frame, given)) + "\n")
    else:
        stdout.write(format_table(solved) + "\n")
    return EXIT_CHOSEN if solved.decision.accepted else EXIT_NO_SOLUTION


def run_stream(
    ctx: SolveContext,
    frame: Frame,
    scale: float,
    roll: float,
    pitch: float,
    last_q: Vec3 | None,
    stdin: TextIO,
    stdout: TextIO,
) -> int:
    """One target a line in, one JSON object a line out; a bad line gives ``{"error": ...}``.

    The last chosen pose carries over to the next line (as the arm would move).
    """
    status = EXIT_CHOSEN
    for line_number, line in enumerate(stdin, start=1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        fields = text.split()
        try:
            if len(fields) not in (3, 5):
                raise InvalidInputError("expected 'x y z' or 'x y z roll_deg pitch_deg'")
            given = (
                parse_number(fields[0], "x") * scale,
                parse_number(fields[1], "y") * scale,
                parse_number(fields[2], "z") * scale,
            )
            r, p = roll, pitch
            if len(fields) == 5:
                r = math.radians(parse_number(fields[3], "roll"))
                p = math.radians(parse_number(fields[4], "pitch"))
            solved = solve_one(ctx, given, frame, r, p, last_q)
        except InvalidInputError as exc:
            stdout.write(json.dumps({"line": line_number, "error": str(exc)}) + "\n")
            status = EXIT_BAD_INPUT
            continue
        doc = solved_to_json(solved, frame, given)
        doc["line"] = line_number
        stdout.write(json.dumps(doc) + "\n")
        stdout.flush()
        if solved.decision.accepted:
            last_q = solved.decision.waypoints[-1]
        elif status == EXIT_CHOSEN:
            status = EXIT_NO_SOLUTION
    return status
