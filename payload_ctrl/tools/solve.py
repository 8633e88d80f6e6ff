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

from payload_ctrl.errors import InvalidInputError
from payload_ctrl.kinematics import (
    ArmModel,
    Choice,
    Frame,
    Mount,
    WorkRegion,
    choose_solution,
    default_arm,
    default_region,
    gravity_in_arm,
)
from payload_ctrl.kinematics.frames import level_to_arm

Vec3 = tuple[float, float, float]

EXIT_CHOSEN = 0
EXIT_NO_SOLUTION = 1
EXIT_BAD_INPUT = 2


@dataclass(frozen=True, slots=True)
class SolveContext:
    """What a solve needs besides the target: the arm, its region and its mount."""

    arm: ArmModel
    region: WorkRegion
    mount: Mount


def parse_number(text: str, what: str) -> float:
    """A finite float from text, else InvalidInputError naming ``what``."""
    try:
        value = float(text)
    except ValueError:
        raise InvalidInputError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise InvalidInputError(f"{what}: {text!r} is not a finite number")
    return value


def parse_pose_deg(text: str) -> Vec3:
    """``T1,T2,T3`` in degrees to radians."""
    parts = text.split(",")
    if len(parts) != 3:
        raise InvalidInputError(f"--from: {text!r} must be three angles T1,T2,T3 in degrees")
    t1, t2, t3 = (math.radians(parse_number(p, "--from")) for p in parts)
    return (t1, t2, t3)


def solve_one(
    ctx: SolveContext,
    target: Vec3,
    frame: Frame,
    roll_rad: float,
    pitch_rad: float,
    last_q: Vec3 | None,
) -> Choice:
    """Turn a target of ``frame`` into the arm frame and choose a solution for it."""
    if abs(roll_rad) >= math.pi / 2 or abs(pitch_rad) >= math.pi / 2:
        raise InvalidInputError("roll and pitch must be within +-90 deg")
    arm_target = (
        level_to_arm(target, roll_rad, pitch_rad, ctx.mount) if frame is Frame.LEVEL else target
    )
    gravity = gravity_in_arm(roll_rad, pitch_rad, ctx.mount)
    return choose_solution(ctx.arm, ctx.region, arm_target, last_q, gravity)


def choice_to_json(choice: Choice, frame: Frame, given: Vec3) -> dict[str, Any]:
    """The ``--json`` document of one choice (SI units)."""
    return {
        "target_m": list(choice.target_m),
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
            for c in choice.candidates
        ],
        "chosen": choice.chosen,
        "verdict": choice.verdict.value,
        "reason": choice.reason,
    }


def format_table(choice: Choice) -> str:
    """Candidates in degrees with their verdicts, then the choice, for people."""
    x, y, z = choice.target_m
    lines = [f"target (arm base frame): x={x:.4f} y={y:.4f} z={z:.4f} m"]
    if choice.candidates:
        lines.append(
            f"{'#':>2} {'branch':<6} {'t1':>8} {'t2':>8} {'t3':>8} {'phi':>8} {'phi_c':>7}"
            f" {'travel':>7}  verdict: reason"
        )
        lines.append(
            f"{'':>2} {'':<6} {'deg':>8} {'deg':>8} {'deg':>8} {'deg':>8} {'deg':>7} {'s':>7}"
        )
    for i, c in enumerate(choice.candidates):
        t1, t2, t3 = (math.degrees(v) for v in c.q)
        lines.append(
            f"{i:>2} {c.branch:<6} {t1:8.3f} {t2:8.3f} {t3:8.3f} {math.degrees(c.phi_rad):8.3f}"
            f" {math.degrees(c.phi_c_rad):7.3f} {c.travel_s:7.3f}  {c.verdict.value}: {c.reason}"
        )
    if choice.chosen is None:
        lines.append(f"no valid solution ({choice.reason}); the arm keeps its last pose")
    else:
        lines.append(f"chosen: {choice.chosen} ({choice.candidates[choice.chosen].branch})")
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``solve`` sub-command's options."""
    parser.add_argument("x", nargs="?", help="target X (m, forward)")
    parser.add_argument("y", nargs="?", help="target Y (m, right)")
    parser.add_argument("z", nargs="?", help="target Z (m, down)")
    parser.add_argument("--mm", action="store_true", help="X Y Z are millimetres")
    parser.add_argument("--frame", default="body", help="body (arm base frame) or level")
    parser.add_argument("--roll", default="0", help="vehicle roll (deg)")
    parser.add_argument("--pitch", default="0", help="vehicle pitch (deg)")
    parser.add_argument("--from", dest="from_pose", help="last pose T1,T2,T3 (deg); default park")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    parser.add_argument(
        "--stdin", action="store_true", help="read 'x y z [roll_deg pitch_deg]' lines, JSON out"
    )


def parse_frame(text: str) -> Frame:
    """``body`` or ``level``."""
    try:
        return Frame(text)
    except ValueError:
        raise InvalidInputError(f"--frame: unknown frame {text!r} (body or level)") from None


def run(args: argparse.Namespace, ctx: SolveContext, stdin: TextIO, stdout: TextIO) -> int:
    """Run ``solve``; raises InvalidInputError on bad arguments."""
    frame = parse_frame(args.frame)
    scale = 0.001 if args.mm else 1.0
    roll = math.radians(parse_number(args.roll, "--roll"))
    pitch = math.radians(parse_number(args.pitch, "--pitch"))
    last_q = parse_pose_deg(args.from_pose) if args.from_pose else None
    if args.stdin:
        if args.x is not None:
            raise InvalidInputError("--stdin takes no X Y Z arguments")
        return run_stream(ctx, frame, scale, roll, pitch, last_q, stdin, stdout)
    if args.z is None:
        raise InvalidInputError("solve needs X Y Z (or --stdin)")
    given = (
        parse_number(args.x, "X") * scale,
        parse_number(args.y, "Y") * scale,
        parse_number(args.z, "Z") * scale,
    )
    choice = solve_one(ctx, given, frame, roll, pitch, last_q)
    if args.json:
        stdout.write(json.dumps(choice_to_json(choice, frame, given)) + "\n")
    else:
        stdout.write(format_table(choice) + "\n")
    return EXIT_CHOSEN if choice.chosen is not None else EXIT_NO_SOLUTION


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
    for number, line in enumerate(stdin, start=1):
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
            choice = solve_one(ctx, given, frame, r, p, last_q)
        except InvalidInputError as exc:
            stdout.write(json.dumps({"line": number, "error": str(exc)}) + "\n")
            status = EXIT_BAD_INPUT
            continue
        doc = choice_to_json(choice, frame, given)
        doc["line"] = number
        stdout.write(json.dumps(doc) + "\n")
        stdout.flush()
        if choice.solution is not None:
            last_q = choice.solution.q
        elif status == EXIT_CHOSEN:
            status = EXIT_NO_SOLUTION
    return status


def default_context() -> SolveContext:
    """The thesis arm, the SPEC work region, no mount offset or rotation."""
    return SolveContext(default_arm(), default_region(), Mount())
