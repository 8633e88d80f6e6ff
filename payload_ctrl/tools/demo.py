"""``payload-ctrl demo``: the whole system on this machine, no hardware.

Starts, as real processes on real pseudo-terminals and loopback UDP:

- the emulated board (``python -m mcu_emulator``) on a pty;
- a simulated vehicle (``python -m sitl_scripts.vehicle``): an autopilot stand-in with a seeded
  hover sway that routes MAVLink between the companion and the ground station, dropping the
  dialect's own messages as ArduPilot would;
- the controller (``payload-ctrl run``) on the pty and the vehicle's companion link, recording;

then runs a scripted ground station (``python -m sitl_scripts.ground_station``: standard
COMMAND_LONG only, through the vehicle): move above the target, descend and grab, lift, park,
release. It prints the timeline and writes a plot of
joints, attitude and magnet state over time.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from payload_ctrl.app.logread import read_messages
from payload_ctrl.config import load_config
from payload_ctrl.core.events import ArmState, MagnetState
from payload_ctrl.extras import require_extra
from payload_ctrl.tools.args import number, output_directory, vector3

MAGNET_NAMES = [m.name for m in MagnetState]
ARM_STATE_NAMES = [a.name for a in ArmState]


class TimelineEvent(NamedTuple):
    """One line of the ground station's timeline: s since it started, what, and details."""

    t_s: float
    what: str
    detail: dict[str, Any]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``demo`` sub-command's options."""
    parser.add_argument(
        "--out",
        type=output_directory,
        default=Path("demo-out"),
        help="folder for the log and the plot",
    )
    parser.add_argument(
        "--target",
        type=vector3("x,y,z in metres", -2.0, 2.0),
        default=(0.10, 0.0, 0.28),
        help="level-frame target x,y,z (m)",
    )
    parser.add_argument(
        "--sway-deg", type=number(0.0, 45.0, "deg"), default=4.0, help="vehicle roll sway (deg)"
    )


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def started(args: list[str], log_path: Path) -> Iterator[subprocess.Popen[str]]:
    """A child process with its stderr in ``log_path``; SIGTERM (then SIGKILL) on the way out."""
    with open(log_path, "w", encoding="utf-8") as err:
        proc = subprocess.Popen(
            args, stdout=subprocess.PIPE, stderr=err, text=True, env={**os.environ}
        )
        try:
            yield proc
        finally:
            stop_process(proc)


def stop_process(proc: subprocess.Popen[Any], timeout_s: float = 5.0) -> int:
    """SIGTERM, then SIGKILL if it has not ended within ``timeout_s``; its exit status."""
    proc.terminate()
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def run(args: argparse.Namespace, config_path: Path | None = None) -> int:
    """Run the demo, the controller with the configuration at ``config_path`` (the defaults when
    None); 0 when the capture cycle completed."""
    require_extra("plots", "payload-ctrl demo")  # its plot, checked before anything starts
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    target: tuple[float, float, float] = args.target
    py = sys.executable
    companion_port, gcs_port = free_udp_port(), free_udp_port()
    stem = out / "demo"
    for suffix in (".tlog", ".board"):
        stem.with_suffix(suffix).unlink(missing_ok=True)
    t0 = time.monotonic()
    # the board's UART speed is the configuration's (board.baud: 115200, or 1 Mbit/s): the
    # emulated board and the controller agree on it as a real board and its companion must
    baud = load_config(config_path).board.baud
    emulator = [py, "-m", "mcu_emulator", "--baud", str(baud)]
    with started(emulator, out / "emulator.log") as board:
        assert board.stdout is not None
        pty = board.stdout.readline().strip()
        print(f"emulated board on {pty}")
        vehicle_args = [
            py, "-m", "sitl_scripts.vehicle",
            "--link", f"udpout:127.0.0.1:{companion_port}",
            "--link", f"udpin:127.0.0.1:{gcs_port}",
            "--sway-deg", str(args.sway_deg),
        ]  # fmt: skip
        controller_args = [
            py, "-m", "payload_ctrl.cli", "run",
            "--mavlink", f"udpin:127.0.0.1:{companion_port}",
            "--board", pty,
            "--log", str(stem),
            *(["--config", str(config_path)] if config_path is not None else []),
        ]  # fmt: skip
        with (
            started(controller_args, out / "controller.log"),
            started(vehicle_args, out / "vehicle.log"),
        ):
            print(
                f"simulated vehicle routing 127.0.0.1:{gcs_port} <-> controller :{companion_port}"
            )
            summary_path = out / "ground_station.json"
            summary_path.unlink(missing_ok=True)
            ground_station = [
                py, "-m", "sitl_scripts.ground_station",
                "--link", f"udpout:127.0.0.1:{gcs_port}",
                "--target", ",".join(str(v) for v in target),
                "--summary", str(summary_path),
            ]  # fmt: skip
            with open(out / "ground_station.log", "w", encoding="utf-8") as gcs_log:
                subprocess.run(ground_station, stdout=gcs_log, stderr=gcs_log, check=False)
            if not summary_path.is_file():
                print("demo failed: the ground station ended without a summary", file=sys.stderr)
                return 1
            summary = json.loads(summary_path.read_text(encoding="utf-8"))
            timeline = [TimelineEvent(**e) for e in summary["timeline"]]
            gcs_start_unix = float(summary["start_unix_s"])
            ok, failure = bool(summary["ok"]), str(summary["timed_out"])
            if failure:
                print(f"demo failed: {failure}", file=sys.stderr)
            if not ok and not failure:
                failure = _first_refused(timeline)
    print(f"\ntimeline (s since the ground station started; {time.monotonic() - t0:.1f} s in all)")
    for e in timeline:
        detail = ", ".join(f"{k}={v}" for k, v in e.detail.items())
        print(f"{e.t_s:8.3f}  {e.what:<11} {detail}")
    plot = out / "demo.png"
    plot_run(stem.with_suffix(".tlog"), plot, timeline, gcs_start_unix, ok, failure)
    print(f"\nrecording: {stem}.tlog, {stem}.board; plot: {plot}")
    print("capture cycle complete" if ok else "capture cycle FAILED")
    return 0 if ok else 1


def run_title(ok: bool, failure: str = "") -> str:
    """The plot's title: a failed run says so, and why."""
    if ok:
        return "payload-ctrl demo: capture cycle complete"
    return "payload-ctrl demo: capture cycle FAILED" + (f" - {failure}" if failure else "")


def _first_refused(timeline: Sequence[Any]) -> str:
    """The first step of the timeline that was not ACCEPTED, as ``name: RESULT``."""
    for e in timeline:
        if e.what == "ack" and e.detail.get("result") != "ACCEPTED":
            return f"{e.detail.get('name')}: {e.detail.get('result')}"
    return ""


def plot_run(
    tlog: Path,
    png: Path,
    timeline: Sequence[Any] = (),
    start_unix_s: float | None = None,
    ok: bool = True,
    failure: str = "",
) -> None:
    """Joints (measured and goal), vehicle roll and pitch, magnet and arm state over the
    timeline's time axis (s since the ground station started), each command a marker; a failed
    run is titled as failed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    att_t, roll, pitch = [], [], []
    arm_t, joints, goals, magnet, arm_state = [], [], [], [], []
    for rec in read_messages(tlog):
        if rec.name == "ATTITUDE" and rec.compid == 1:
            att_t.append(rec.time_s)
            roll.append(math.degrees(rec.fields["roll"]))
            pitch.append(math.degrees(rec.fields["pitch"]))
        elif rec.name == "PAYLOAD_ARM_STATUS":
            arm_t.append(rec.time_s)
            joints.append([math.degrees(v) for v in rec.fields["joints"]])
            goals.append([math.degrees(v) for v in rec.fields["joints_goal"]])
            magnet.append(rec.fields["magnet_state"])
            arm_state.append(rec.fields["arm_state"])
    if not arm_t:
        return
    t0 = start_unix_s if start_unix_s is not None else min(arm_t[0], *att_t[:1])
    fig, axes = plt.subplots(
        4, 1, figsize=(11, 9), sharex=True, gridspec_kw={"height_ratios": [3, 2, 1.2, 1.2]}
    )
    ax_j, ax_a, ax_m, ax_s = axes
    at = [t - t0 for t in arm_t]
    for i, color in enumerate(("tab:blue", "tab:orange", "tab:green")):
        ax_j.plot(at, [q[i] for q in joints], color=color, label=f"J{i + 1} measured")
        ax_j.plot(at, [q[i] for q in goals], color=color, linestyle="--", linewidth=0.9,
                  label=f"J{i + 1} goal")  # fmt: skip
    ax_j.set_ylabel("joint (deg)")
    ax_a.plot([t - t0 for t in att_t], roll, label="roll", linewidth=0.8)
    ax_a.plot([t - t0 for t in att_t], pitch, label="pitch", linewidth=0.8)
    ax_a.set_ylabel("vehicle (deg)")
    ax_m.step(at, magnet, where="post")
    ax_m.set_yticks(range(len(MAGNET_NAMES)), MAGNET_NAMES, fontsize=7)
    ax_m.set_ylabel("magnet")
    ax_s.step(at, arm_state, where="post", color="tab:purple")
    ax_s.set_yticks(range(len(ARM_STATE_NAMES)), ARM_STATE_NAMES, fontsize=7)
    ax_s.set_ylabel("arm")
    ax_s.set_xlabel("time since the ground station started (s), as in the timeline")
    commands = [e for e in timeline if e.what == "command"]
    for k, e in enumerate(commands):
        for ax in axes:
            ax.axvline(e.t_s, color="gray", linestyle=":", linewidth=0.9)
        # staggered in height: steps a few ms apart must not write over each other
        ax_j.annotate(e.detail.get("name", ""), (e.t_s, 1.0), xycoords=("data", "axes fraction"),
                      xytext=(2, 3 + 10 * (k % 3)), textcoords="offset points", fontsize=7,
                      va="bottom", annotation_clip=False)  # fmt: skip
    for ax in (ax_j, ax_a):
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.suptitle(run_title(ok, failure), color="black" if ok else "tab:red")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    fig.savefig(png, dpi=100)
    plt.close(fig)
