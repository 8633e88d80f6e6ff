"""The review of a replayed flight: a CSV, a text summary and one self-contained HTML page.

``ReviewCollector`` listens to a replay (``payload_ctrl.app.replay``) and keeps the series a
person looks at: the arm's state at 10 Hz (joints measured and commanded, phi_c, magnet, arm
state, tilt, the magnet's distance from its goal and from an intercept's target, the core's
refusal count), the raw attitude samples with the controller's own filter estimate, the
commands and refusals. ``write_review`` adds what the .tlog itself says (``review_log``: flight
info, messages, modes and mission, commands with their answers, the arm's own counters) and
writes, in ``DIR``:

- ``arm_state.csv``: the arm's state over time (``CSV_COLUMNS``);
- ``summary.txt``: the headline figures;
- ``index.html``: all of it with interactive figures (``review_page``, ``review_plots``).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from payload_ctrl.app.divergence import result_text
from payload_ctrl.app.explain import REQUESTS, describe_request
from payload_ctrl.app.process import PayloadProcess
from payload_ctrl.app.replay_result import ReplayListener, ReplayResult, seen_text
from payload_ctrl.app.review_log import FlightLog
from payload_ctrl.app.wiring import controller_settings
from payload_ctrl.config import Config
from payload_ctrl.core.events import (
    BoardCommandOut,
    BoardStatus,
    InputEvent,
    MagnetAction,
    MagnetCommandOut,
    MagnetState,
    OutputEvent,
    RequestState,
    RequestUpdate,
    StatusText,
)
from payload_ctrl.estimation.attitude import AttitudeFilter
from payload_ctrl.estimation.samples import AttitudeSample
from payload_ctrl.kinematics.forward import forward
from payload_ctrl.mavlink.ids import MavResult
from payload_ctrl.vectors import NAN3, Vec3

SAMPLE_PERIOD_S = 0.1
"""The arm's state is sampled this often (s), as its MAVLink status is sent."""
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
    "tracking_error_mm",
    "target_distance_mm",
    "refusals",
)
"""The columns of ``arm_state.csv`` (and of ``ReviewCollector.states``, time in s since the
flight's start): tracking error is the magnet's distance from where the goal joints put it,
target distance the magnet's from an intercept's tracked target, refusals the replayed core's
own count so far (all runs)."""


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
    """The refused answers (COMMAND_ACK), by ``DENIED (WORK_REGION)``-style name."""
    counted: list[dict[str, int]] = field(default_factory=list)
    """The core's own refusal counters (``ControllerStatus.refusals``) of each run's process,
    by reason: answered requests and streamed targets alike."""
    grabs: list[tuple[float, float]] = field(default_factory=list)
    """(s, mm) at each grab the core sent: the magnet's distance from an intercept's target then
    (NaN outside an intercept)."""
    magnet_on: list[tuple[float, float]] = field(default_factory=list)
    """(s, mm) at each first report of the magnet ON: the same distance then."""
    texts: list[tuple[float, str, str]] = field(default_factory=list)
    """(s, severity, text) of the replayed core's STATUSTEXTs: the arm's messages of a
    what-if, which the log does not hold."""
    captures: int = 0
    releases: int = 0
    _next_sample_s: float = -math.inf
    _filter: AttitudeFilter = field(init=False)
    _goal: tuple[float, float, float] | None = None
    _pending: dict[int, Marker] = field(default_factory=dict)
    _core_refusal: tuple[float, str] = (math.nan, "")
    _process: PayloadProcess | None = None
    _grab_sent: bool = False
    _magnet_on: bool = False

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
                self._grab_sent = self._grab_sent or out.action is MagnetAction.GRAB
            elif isinstance(out, RequestUpdate):
                self._request_update(now, out)
            elif isinstance(out, StatusText):
                self.texts.append((now, out.severity.name, out.text))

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
        core = process.core
        if self._grab_sent:  # the pass that sent the grab: how far the magnet was from the target
            self._grab_sent = False
            self.grabs.append((now, core.target_distance_m(now) * 1000.0))
        on = core.magnet_state is MagnetState.ON
        if on and not self._magnet_on:  # the board reports it on: where the magnet came on
            self.magnet_on.append((now, core.target_distance_m(now) * 1000.0))
        self._magnet_on = on
        if now < self._next_sample_s:
            return
        self._next_sample_s = now + SAMPLE_PERIOD_S
        s = process.core.status(now)
        if s.magnet is MagnetState.ON and self.states and self.states[-1][2] != "ON":
            self.captures += 1
        if s.magnet is MagnetState.OFF and self.states and self.states[-1][2] != "OFF":
            self.releases += 1
        deg = math.degrees
        if process is not self._process:  # each run is replayed on a fresh process
            self._process = process
            self.counted.append({})
        self.counted[-1].update({r.name: n for r, n in s.refusals.items() if n})
        arm = process.core.settings.arm
        tracking = (
            math.dist(s.end_effector_m, forward(arm, s.goal_q).end_effector)
            if all(math.isfinite(v) for v in (*s.goal_q, *s.end_effector_m))
            else math.nan
        )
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
                tracking * 1000.0,
                process.core.target_distance_m(now) * 1000.0,
                sum(sum(run.values()) for run in self.counted),
            )
        )

    def refusals_counted(self) -> dict[str, int]:
        """The core's refusal counters over all runs, by reason."""
        total: dict[str, int] = {}
        for run in self.counted:
            for name, n in run.items():
                total[name] = total.get(name, 0) + n
        return total

    def divergence(self, divergence: Any, explanation: dict[str, Any]) -> None:
        text = explanation.get("recorded") or explanation.get("reproduced") or ""
        self.markers.append(Marker(divergence.time_s, "divergence", text, self.measured_q))


# ---------------------------------------------------------------- writing it out


def write_review(out: Path, stem: Path, c: ReviewCollector, result: ReplayResult) -> Path:
    """Write the review of ``stem`` into ``out``; returns the HTML page's path."""
    from payload_ctrl.app.review_log import read_flight_log
    from payload_ctrl.app.review_page import page_html
    from payload_ctrl.app.review_plots import attitude_figure, poses_figure, timeline_figure

    out.mkdir(parents=True, exist_ok=True)
    t0 = result.start_s
    with open(out / "arm_state.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for row in c.states:
            w.writerow([f"{row[0] - t0:.3f}", *(_cell(v) for v in row[1:])])
    log = read_flight_log(stem.with_suffix(".tlog"), result.start_unix_s, result.own_ids)
    facts = summary_facts(c, result, log)
    text = [f"flight review: {stem}", ""] + [f"{k:>28}: {v}" for k, v in facts.items()]
    (out / "summary.txt").write_text("\n".join(text) + "\n", encoding="utf-8")
    figures = {
        "timeline": timeline_figure(c, result, log),
        "attitude": attitude_figure(c),
        "poses": poses_figure(c, t0),
    }
    page = out / "index.html"
    page.write_text(page_html(stem, facts, c, result, log, figures), encoding="utf-8")
    return page


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.4f}"
    return str(v)


def _counts(counts: dict[str, int]) -> str:
    return ", ".join(f"{k} x{v}" for k, v in sorted(counts.items()))


def refusals_text(c: ReviewCollector, log: FlightLog) -> str:
    """The refusals as the arm counted them: the recorded arm's own status counter (its
    PAYLOAD_ARM_STATUS.refusal_count over the flight), the replayed core's counters by reason
    (answered requests and streamed targets), and the answers that were refusals."""
    counted = c.refusals_counted()
    recorded = log.arm_refusals.total
    parts = [
        f"{recorded} counted by the recorded arm (its status)"
        + (f", latest reasons {_counts(log.last_refusal)}" if log.last_refusal else "")
        if recorded is not None
        else "no status of the arm in the log",
        f"{sum(counted.values())} by the replayed core"
        + (f" ({_counts(counted)})" if counted else ""),
        f"answered as refused: {_counts(c.refusals) or 'none'}",
    ]
    return "; ".join(parts)


def _worst(values: list[float]) -> float | None:
    finite = [v for v in values if math.isfinite(v)]
    return max(finite) if finite else None


def summary_facts(c: ReviewCollector, result: ReplayResult, log: FlightLog) -> dict[str, str]:
    """The review's headline figures, in words."""
    time_in: dict[str, float] = {}
    for a, b in zip(c.states, c.states[1:], strict=False):
        time_in[a[1]] = time_in.get(a[1], 0.0) + b[0] - a[0]
    tilt = _worst([row[13] for row in c.states])
    tracking = _worst([row[16] for row in c.states if row[1] == "HOLDING"])
    near = [row[17] for row in c.states if math.isfinite(row[17])]
    grabs = ", ".join(f"{mm:.0f} mm" for _, mm in c.grabs if math.isfinite(mm))
    took = ", ".join(f"{mm:.0f} mm" for _, mm in c.magnet_on if math.isfinite(mm))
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
        "refusals": refusals_text(c, log),
        "time in each state": ", ".join(f"{k} {v:.1f} s" for k, v in time_in.items()) or "-",
        "worst tilt": f"{tilt:.1f} deg" if tilt is not None else "-",
        "worst tracking error (hold)": (
            f"{tracking:.1f} mm (the magnet from where its goal joints put it)"
            if tracking is not None
            else "no hold"
        ),
        "magnet to target (intercept)": (
            f"closest {min(near):.0f} mm"
            + (f", at each grab sent {grabs}" if grabs else "")
            + (f", as the magnet came on {took}" if took else "")
            if near
            else "no intercept"
        ),
        "commands in the log": (
            f"{len(log.commands.rows)}, "
            f"{sum(1 for r in log.commands.rows if r.result is None)} without an answer"
        ),
        "the arm's errors / link drops": (
            f"{log.arm_errors.total} / {log.arm_link_drops.total} (its status counters)"
            if log.arm_errors.total is not None
            else "no status of the arm in the log"
        ),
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
