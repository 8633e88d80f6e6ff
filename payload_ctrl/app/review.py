"""The review of a replayed flight: CSV, plots, a text summary and one self-contained HTML page.

``ReviewCollector`` listens to a replay (``payload_ctrl.app.replay``) and keeps the series a
person looks at: the arm's state at 10 Hz (joints measured and commanded, phi_c, magnet, arm
state, tilt), the raw attitude samples with the controller's own filter estimate, the commands
and refusals. ``write_review`` turns them into, in ``DIR``:

- ``arm_state.csv``: the arm's state over time;
- ``attitude.png``: roll and pitch as sent, as filtered, and filterpy's RTS smoother of the same
  samples as the offline reference, with the filter's error against it;
- ``timeline.png``: joints commanded and measured, phi_c, magnet and arm state on one time axis,
  commands and refusals as markers;
- ``poses.png``: the arm inside its work region (side view) at each command and refusal;
- ``summary.txt`` and ``index.html`` (the pictures inlined: one file to send).
"""

from __future__ import annotations

import base64
import csv
import html
import math
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from payload_ctrl.app.divergence import result_text
from payload_ctrl.app.explain import REQUESTS, describe_request
from payload_ctrl.app.process import PayloadProcess
from payload_ctrl.app.region_style import ALLOWED_STYLE, KEEP_OUT_STYLE
from payload_ctrl.app.replay_result import ReplayListener, ReplayResult, seen_text
from payload_ctrl.app.wiring import controller_settings
from payload_ctrl.config import Config
from payload_ctrl.core.events import (
    ArmState,
    BoardCommandOut,
    BoardStatus,
    InputEvent,
    MagnetCommandOut,
    MagnetState,
    OutputEvent,
    RequestState,
    RequestUpdate,
)
from payload_ctrl.estimation.attitude import AttitudeFilter
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.kinematics.forward import forward
from payload_ctrl.mavlink.ids import MavResult
from payload_ctrl.vectors import NAN3, Vec3

SAMPLE_PERIOD_S = 0.1
"""The arm's state is sampled this often (s), as its MAVLink status is sent."""
MAX_POSES = 12
"""Pose snapshots drawn at most (the first ones)."""
CSV_COLUMNS = (
    "time_s",
    "arm_state",
    "magnet",
    "q1_deg",
    "q2_deg",
    "q3_deg",
    "goal_q1_deg",
    "goal_q2_deg",
    "goal_q3_deg",
    "x_m",
    "y_m",
    "z_m",
    "phi_c_deg",
    "tilt_deg",
    "board_alive",
    "attitude_fresh",
)


@dataclass(frozen=True, slots=True)
class Marker:
    """A moment that matters: a command taken, a refusal, a divergence (Unix s)."""

    time_s: float
    kind: str
    text: str
    joints_rad: tuple[float, float, float] | None = None
    goal_rad: tuple[float, float, float] | None = None


@dataclass
class ReviewCollector(ReplayListener):
    """The series of one replay (memory grows with the flight: a review is for people)."""

    config: Config
    states: list[tuple[Any, ...]] = field(default_factory=list)
    attitude: list[tuple[float, float, float, float, float]] = field(default_factory=list)
    """(companion s, vehicle s, roll, pitch (rad) as sent, filtered roll, filtered pitch)."""
    commanded: list[tuple[float, tuple[float, float, float]]] = field(default_factory=list)
    measured_q: Vec3 = NAN3
    markers: list[Marker] = field(default_factory=list)
    refusals: dict[str, int] = field(default_factory=dict)
    captures: int = 0
    releases: int = 0
    _next_sample_s: float = -math.inf
    _filter: AttitudeFilter = field(init=False)
    _goal: tuple[float, float, float] | None = None
    _pending: dict[int, Marker] = field(default_factory=dict)
    _core_refusal: tuple[float, str] = (math.nan, "")

    def __post_init__(self) -> None:
        self._filter = AttitudeFilter(controller_settings(self.config).attitude_filter)

    def core_step(self, now: float, event: InputEvent, outputs: list[OutputEvent]) -> None:
        if isinstance(event, AttitudeSample):
            if self._filter.update(event).accepted:
                est = self._filter.latest()
                if est is not None:
                    self.attitude.append(
                        (event.time_boot_s - event.delay_s, event.roll, event.pitch, est.roll,
                         est.pitch)
                    )  # fmt: skip
        elif isinstance(event, BoardStatus):
            self.measured_q = event.joints_rad
        elif isinstance(event, REQUESTS):
            self._pending[event.request_id] = Marker(now, "command", describe_request(event))
        for out in outputs:  # the goal first: a request's answer may come before its command
            if isinstance(out, BoardCommandOut):
                self.commanded.append((now, out.joints_rad))
                self._goal = out.joints_rad
        for out in outputs:
            if isinstance(out, MagnetCommandOut):
                self.markers.append(Marker(now, "magnet", out.action.name, self.measured_q))
            elif isinstance(out, RequestUpdate):
                self._request_update(now, out)

    def _request_update(self, now: float, out: RequestUpdate) -> None:
        pending = self._pending.pop(out.request_id, None)
        if pending is not None and out.state in (RequestState.IN_PROGRESS, RequestState.DONE):
            self.markers.append(
                Marker(pending.time_s, "command", pending.text, self.measured_q, self._goal)
            )
        if out.state in (RequestState.REFUSED, RequestState.FAILED, RequestState.BUSY):
            self._core_refusal = (now, out.text)

    def answer(self, side: str, decision: Any, result: int, refusal: int) -> None:
        """Every command not accepted is a refusal marker: the core's (with its text) and the
        MAVLink component's own (busy, not in control, bad parameters)."""
        if side != "reproduced" or result == MavResult.ACCEPTED:
            return
        name = result_text(result, refusal)
        self.refusals[name] = self.refusals.get(name, 0) + 1
        when, text = self._core_refusal
        why = text if when == decision.time_s and text else decision.text
        self.markers.append(
            Marker(decision.time_s, "refusal", f"{name}: {why}", self.measured_q, self._goal)
        )

    def tick(self, now: float, process: PayloadProcess) -> None:
        if now < self._next_sample_s:
            return
        self._next_sample_s = now + SAMPLE_PERIOD_S
        s = process.core.status(now)
        if s.magnet is MagnetState.ON and self.states and self.states[-1][2] != "ON":
            self.captures += 1
        if s.magnet is MagnetState.OFF and self.states and self.states[-1][2] != "OFF":
            self.releases += 1
        deg = math.degrees
        self.states.append(
            (
                now,
                s.arm_state.name,
                s.magnet.name,
                *(deg(v) for v in s.measured_q),
                *(deg(v) for v in s.goal_q),
                *s.end_effector_m,
                deg(s.phi_c_rad),
                deg(s.tilt_rad),
                int(s.board_alive),
                int(s.attitude_fresh),
            )
        )

    def divergence(self, divergence: Any, explanation: dict[str, Any]) -> None:
        text = explanation.get("recorded") or explanation.get("reproduced") or ""
        self.markers.append(Marker(divergence.time_s, "divergence", text, self.measured_q))


# ---------------------------------------------------------------- the attitude reference


def rts_reference(
    times: np.ndarray, angles: np.ndarray, accel_std: float, value_std: float
) -> np.ndarray:
    """filterpy's RTS smoother of one angle: a constant-rate Kalman filter over all samples,
    forward and back (the offline best estimate the live filter is measured against)."""
    from filterpy.common import Q_discrete_white_noise
    from filterpy.kalman import KalmanFilter

    n = len(times)
    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.x = np.array([[angles[0]], [0.0]])
    kf.P = np.diag([value_std**2, 1.0])
    kf.H = np.array([[1.0, 0.0]])
    kf.R = np.array([[value_std**2]])
    xs = np.zeros((n, 2, 1))
    ps = np.zeros((n, 2, 2))
    fs = np.zeros((n, 2, 2))
    qs = np.zeros((n, 2, 2))
    for i in range(n):
        dt = max(float(times[i] - times[i - 1]), 1e-4) if i else 1e-4
        f = np.array([[1.0, dt], [0.0, 1.0]])
        q = Q_discrete_white_noise(dim=2, dt=dt, var=accel_std**2)
        kf.predict(F=f, Q=q)
        kf.update(np.array([[angles[i]]]))
        xs[i], ps[i], fs[i], qs[i] = kf.x, kf.P, f, q
    smoothed, _, _, _ = kf.rts_smoother(xs, ps, fs, qs)
    return np.asarray(smoothed[:, 0, 0])


# ---------------------------------------------------------------- writing it out


def write_review(out: Path, stem: Path, c: ReviewCollector, result: ReplayResult) -> Path:
    """Write the review of ``stem`` into ``out``; returns the HTML page's path."""
    import matplotlib

    matplotlib.use("Agg")
    out.mkdir(parents=True, exist_ok=True)
    t0 = result.start_s
    with open(out / "arm_state.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for row in c.states:
            w.writerow([f"{row[0] - t0:.3f}", *(_cell(v) for v in row[1:])])
    pictures = {
        "timeline.png": _plot_timeline(out / "timeline.png", c, result),
        "attitude.png": _plot_attitude(out / "attitude.png", c),
        "poses.png": _plot_poses(out / "poses.png", c, t0),
    }
    facts = summary_facts(c, result)
    text = [f"flight review: {stem}", ""] + [f"{k:>28}: {v}" for k, v in facts.items()]
    (out / "summary.txt").write_text("\n".join(text) + "\n", encoding="utf-8")
    page = out / "index.html"
    page.write_text(_html(stem, facts, c, result, pictures, out), encoding="utf-8")
    return page


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.4f}"
    return str(v)


def summary_facts(c: ReviewCollector, result: ReplayResult) -> dict[str, str]:
    """The review's headline figures, in words."""
    time_in: dict[str, float] = {}
    for a, b in zip(c.states, c.states[1:], strict=False):
        time_in[a[1]] = time_in.get(a[1], 0.0) + b[0] - a[0]
    tilts = [row[13] for row in c.states if not math.isnan(row[13])]
    tracking = [
        max(abs(row[3 + i] - row[6 + i]) for i in range(3))
        for row in c.states
        if row[1] == "HOLDING" and not any(math.isnan(v) for v in row[3:9])
    ]
    first = result.first_divergence
    verdict = (
        "what-if (emulated board)"
        if result.emulated_board
        else "same decisions as recorded"
        if result.same
        else f"{result.divergences} differences"
    )
    facts = {
        "verdict": verdict,
        "first difference": (
            f"{first['time_s']} s: {first.get('recorded') or first.get('reproduced')}"
            + (f" - {first['reason']}" if first.get("reason") else "")
            if first
            else "none"
        ),
        "duration": f"{result.duration_s:.1f} s",
        "captures / releases": f"{c.captures} / {c.releases}",
        "commands taken": str(sum(1 for m in c.markers if m.kind == "command")),
        "refusals": ", ".join(f"{k} x{v}" for k, v in sorted(c.refusals.items())) or "none",
        "time in each state": ", ".join(f"{k} {v:.1f} s" for k, v in time_in.items()) or "-",
        "worst tilt": f"{max(tilts):.1f} deg" if tilts else "-",
        "worst tracking error (hold)": f"{max(tracking):.2f} deg" if tracking else "no hold",
        "board commands rec/rep": f"{result.board['recorded']} / {result.board['reproduced']}",
        "the recording held": seen_text(result.seen) or "one run, as recorded",
        "link health": (
            f"{result.board_reports} board reports, board drops {result.board_drops or 'none'}, "
            f"MAVLink drops {result.mavlink_drops or 'none'}, {result.board['recorded_resends']} "
            f"re-sends, {result.board['recorded_pings']} pings"
        ),
    }
    if result.divergences and not result.emulated_board:
        facts["arm state shown"] = (
            "as the recorded board reported it (the replayed decisions did not move it); "
            "--emulate-board shows what they would have done"
        )
    if result.notes:
        facts["notes"] = "; ".join(result.notes)
    return facts


def _markers(axes: list[Any], c: ReviewCollector, t0: float) -> None:
    styles = {"command": ("tab:olive", "-"), "refusal": ("tab:red", "--"), "divergence":
              ("black", ":"), "magnet": ("tab:purple", "-.")}  # fmt: skip
    for m in c.markers:
        color, style = styles[m.kind]
        for ax in axes:
            ax.axvline(m.time_s - t0, color=color, linestyle=style, linewidth=0.9, alpha=0.7)


def _plot_timeline(png: Path, c: ReviewCollector, result: ReplayResult) -> Path:
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    t0 = result.start_s
    t = np.array([row[0] - t0 for row in c.states])
    fig, axes = plt.subplots(
        4, 1, figsize=(11, 9), sharex=True, gridspec_kw={"height_ratios": [3, 1.5, 1.2, 1.2]}
    )
    ax_j, ax_phi, ax_mag, ax_arm = axes
    colors = ("tab:blue", "tab:orange", "tab:green")
    if len(t):
        for i in range(3):
            ax_j.plot(
                t, [row[3 + i] for row in c.states], color=colors[i], label=f"J{i + 1} measured"
            )
        for i in range(3):
            ct = [tc - t0 for tc, _ in c.commanded] + [t[-1]]
            cq = [math.degrees(q[i]) for _, q in c.commanded]
            if cq:
                ax_j.step(ct, [*cq, cq[-1]], where="post", color=colors[i], linestyle="--",
                          linewidth=1, label=f"J{i+1} commanded")  # fmt: skip
        ax_phi.plot(t, [row[12] for row in c.states], color="tab:brown")
        ax_mag.step(t, [MagnetState[row[2]].value for row in c.states], where="post")
        ax_arm.step(t, [ArmState[row[1]].value for row in c.states], where="post")
    ax_j.set_ylabel("joint (deg)")
    ax_phi.set_ylabel("phi_c (deg)")
    ax_mag.set_yticks([m.value for m in MagnetState], [m.name for m in MagnetState], fontsize=7)
    ax_mag.set_ylabel("magnet")
    ax_arm.set_yticks([a.value for a in ArmState], [a.name for a in ArmState], fontsize=7)
    ax_arm.set_ylabel("arm")
    ax_arm.set_xlabel("time since the flight's start (s)")
    _markers(list(axes), c, t0)
    handles, _ = ax_j.get_legend_handles_labels()
    handles += [
        Line2D([], [], color="tab:olive", label="command taken"),
        Line2D([], [], color="tab:red", linestyle="--", label="refusal"),
        Line2D([], [], color="tab:purple", linestyle="-.", label="magnet action"),
        Line2D([], [], color="black", linestyle=":", label="differs from recording"),
    ]
    fig.legend(handles=handles, loc="upper center", ncol=5, fontsize=8, frameon=False,
               bbox_to_anchor=(0.5, 0.955))  # fmt: skip
    title = "flight timeline" if result.same else "flight timeline - DIFFERS from the recording"
    fig.suptitle(title, color="black" if result.same else "tab:red")
    fig.tight_layout(rect=(0, 0, 1, 0.9))
    fig.savefig(png, dpi=90)
    plt.close(fig)
    return png


def _plot_attitude(png: Path, c: ReviewCollector) -> Path:
    import matplotlib.pyplot as plt

    fig, (ax_a, ax_e) = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True,
                                     gridspec_kw={"height_ratios": [2, 1]})  # fmt: skip
    if len(c.attitude) >= 3:
        a = np.array(c.attitude)
        t = a[:, 0] - a[0, 0]
        fc = controller_settings(c.config).attitude_filter
        for col, name, color in ((1, "roll", "tab:blue"), (2, "pitch", "tab:orange")):
            ref = rts_reference(a[:, 0], a[:, col], fc.roll_pitch_accel_std_rad_s2,
                                fc.roll_pitch_std_rad)  # fmt: skip
            ax_a.plot(t, np.degrees(a[:, col]), ".", color=color, markersize=2, alpha=0.4,
                      label=f"{name} as sent")  # fmt: skip
            ax_a.plot(t, np.degrees(a[:, col + 2]), color=color, linewidth=1,
                      label=f"{name} filtered (live filter)")  # fmt: skip
            ax_a.plot(t, np.degrees(ref), color="black" if col == 1 else "dimgray",
                      linestyle="--", linewidth=0.8, label=f"{name} RTS reference")  # fmt: skip
            ax_e.plot(t, np.degrees(a[:, col + 2] - ref), color=color, linewidth=0.8,
                      label=f"{name} filter - reference")  # fmt: skip
    else:
        ax_a.text(0.5, 0.5, "no attitude in this log", ha="center", transform=ax_a.transAxes)
    ax_a.set_ylabel("angle (deg)")
    ax_e.set_ylabel("error (deg)")
    ax_e.set_xlabel("vehicle time since the first sample (s)")
    for ax in (ax_a, ax_e):
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.suptitle("vehicle attitude: as sent, filtered, and the RTS smoother as reference")
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)
    return png


def _plot_poses(png: Path, c: ReviewCollector, t0: float) -> Path:
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    arm = c.config.to_arm_model()
    region = c.config.to_work_region()
    moments = [m for m in c.markers if m.kind in ("command", "refusal") and m.joints_rad]
    moments = moments[:MAX_POSES]
    cols = min(4, max(1, len(moments)))
    rows = max(1, math.ceil(len(moments) / cols))
    width = max(3.2 * cols, 8.0)  # room for the title
    fig, axes = plt.subplots(rows, cols, figsize=(width, 3.4 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.set_visible(False)
    span = arm.a1 + arm.a2 + arm.a3
    for ax, m in zip(axes.ravel(), moments, strict=False):
        ax.set_visible(True)
        for box, box_style in [(b, ALLOWED_STYLE) for b in region.allowed] + [
            (b, KEEP_OUT_STYLE) for b in region.keep_out
        ]:
            size = (box.hi[0] - box.lo[0], box.hi[2] - box.lo[2])
            ax.add_patch(Rectangle((box.lo[0], box.lo[2]), *size, fill=False, **box_style))
        for q, style, label in ((m.joints_rad, "o-", "measured"), (m.goal_rad, "x--", "goal")):
            if q is None or any(math.isnan(v) for v in q):
                continue
            p = forward(arm, q)
            xs = [0.0, p.joint2[0], p.joint3[0], p.end_effector[0]]
            zs = [0.0, p.joint2[2], p.joint3[2], p.end_effector[2]]
            ax.plot(xs, zs, style, color="tab:blue" if label == "measured" else "gray",
                    label=label)  # fmt: skip
        color = "tab:red" if m.kind == "refusal" else "tab:green"
        title = textwrap.shorten(f"{m.time_s - t0:.1f} s: {m.text}", 90)
        ax.set_title("\n".join(textwrap.wrap(title, 45)), fontsize=7, color=color)
        ax.set_xlim(-span, span)
        ax.set_ylim(span + arm.d1, -0.05)  # Z down, as on the vehicle
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
        ax.set_xlabel("x (m)", fontsize=7)
        ax.set_ylabel("z (m)", fontsize=7)
    if not moments:
        axes[0, 0].set_visible(True)
        axes[0, 0].text(0.5, 0.5, "no command or refusal", ha="center")
    else:
        axes[0, 0].legend(fontsize=6, loc="lower left")
    fig.suptitle("the arm in its work region (side view, x forward, z down; green: allowed)")
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)
    return png


def _html(
    stem: Path,
    facts: dict[str, str],
    c: ReviewCollector,
    result: ReplayResult,
    pictures: dict[str, Path],
    out: Path,
) -> str:
    e = html.escape
    rows = "".join(f"<tr><th>{e(k)}</th><td>{e(v)}</td></tr>" for k, v in facts.items())
    first = result.first_divergence or {}
    first_rows = "".join(f"<tr><th>{e(k)}</th><td>{e(str(v))}</td></tr>" for k, v in first.items())
    t0 = result.start_s
    events = "".join(
        f"<tr class='{m.kind}'><td>{m.time_s - t0:.2f}</td><td>{m.kind}</td>"
        f"<td>{e(m.text)}</td></tr>"
        for m in sorted(c.markers, key=lambda m: m.time_s)[:500]
    )
    images = "".join(
        f"<figure><img id='{name.split('.')[0]}' alt='{name}' "
        f"src='data:image/png;base64,{base64.b64encode(path.read_bytes()).decode()}'>"
        f"<figcaption>{name}</figcaption></figure>"
        for name, path in pictures.items()
    )
    verdict_class = "same" if result.same else "differs"
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>flight review: {e(stem.name)}</title>
<style>
body {{ font-family: sans-serif; margin: 1.5em; max-width: 1100px; }}
table {{ border-collapse: collapse; margin-bottom: 1em; }}
th, td {{ border: 1px solid #ccc; padding: 2px 8px; text-align: left; font-size: 0.9em; }}
th {{ background: #f4f4f4; }}
.same {{ color: #176917; }} .differs {{ color: #b00; }}
tr.refusal td {{ color: #b00; }} tr.divergence td {{ font-weight: bold; }}
img {{ max-width: 100%; border: 1px solid #ddd; }}
</style></head><body>
<h1>flight review: {e(stem.name)}</h1>
<p class="{verdict_class}"><b>{e(facts["verdict"])}</b></p>
<h2>summary</h2><table>{rows}</table>
{f"<h2>first difference</h2><table>{first_rows}</table>" if first else ""}
<h2>pictures</h2>{images}
<h2>events</h2><table><tr><th>time (s)</th><th>kind</th><th>what</th></tr>{events}</table>
<p>arm state over time: <code>{e(str(out / "arm_state.csv"))}</code></p>
<script>
// how many pictures the browser could show (checked by the tests in headless Chromium)
window.addEventListener("load", () => {{
  const shown = [...document.images].filter(i => i.complete && i.naturalWidth > 0).length;
  document.body.dataset.shown = String(shown);
}});
</script>
</body></html>
"""
