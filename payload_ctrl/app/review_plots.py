"""The review's interactive figures (plotly): the flight's timeline, the attitude against its
offline reference, and the arm in its work region at each command and refusal.

plotly (``plotly.graph_objects``) draws in the browser from JSON: zoom (drag a box, double-click
back), pan and a hover box naming each value; the timeline's rows share one time axis, so a zoom
on one row zooms them all. ``review_page`` inlines plotly.js once, so the page needs no network.
Times are seconds since the flight's start.
"""

from __future__ import annotations

import math
import textwrap
from typing import TYPE_CHECKING, Any

import numpy as np

from payload_ctrl.app.region_style import ALLOWED_COLOR, KEEP_OUT_COLOR
from payload_ctrl.app.wiring import controller_settings
from payload_ctrl.core.events import ArmState, MagnetState
from payload_ctrl.kinematics.forward import forward

if TYPE_CHECKING:
    from payload_ctrl.app.replay_result import ReplayResult
    from payload_ctrl.app.review import ReviewCollector
    from payload_ctrl.app.review_log import FlightLog

MAX_POINTS = 20_000
"""Points drawn per series at most (a longer one is thinned evenly: an hour's 100 Hz attitude
would make the page slow)."""
DIGITS = 3
"""Decimals the timeline's numbers keep (ms, 0.001 deg, um: far below what a plot shows; the
attitude's arrays go as float32, which plotly sends as binary)."""
MAX_POSES = 12
"""Pose snapshots drawn at most (the first ones)."""
JOINT_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c")
MARKER_STYLE = {
    "command": ("#6b8e23", "triangle-up"),
    "refusal": ("#d62728", "x"),
    "magnet": ("#9467bd", "diamond"),
    "divergence": ("black", "star"),
}
"""Colour and symbol of each kind of moment on the timeline's events row."""
TIMELINE_ROWS = (
    ("joints (deg)", 3.0),
    ("distance (mm)", 2.0),
    ("arm", 1.2),
    ("magnet", 1.0),
    ("mission item", 1.2),
    ("refusals", 1.2),
    ("events", 1.0),
)
"""The timeline's rows: y axis title and relative height."""


def _thin(n: int) -> slice:
    return slice(None, None, max(1, math.ceil(n / MAX_POINTS)))


def _column(rows: list[tuple[Any, ...]], i: int) -> list[Any]:
    """Column ``i`` of ``rows``, numbers to ``DIGITS`` decimals."""
    return [round(row[i], DIGITS) if isinstance(row[i], float) else row[i] for row in rows]


def timeline_figure(c: ReviewCollector, result: ReplayResult, log: FlightLog) -> Any:
    """Joints measured and commanded; the magnet's distance from its goal and from the tracked
    target; arm and magnet states; the autopilot's mission item and mode; the refusals counted
    (the replayed core's and the recorded arm's); each command, refusal, magnet action and
    difference as a point that names itself on hover."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    t0 = result.start_s
    rows = c.states[_thin(len(c.states))]
    fig = make_subplots(
        rows=len(TIMELINE_ROWS),
        cols=1,
        shared_xaxes=True,
        vertical_spacing=0.012,
        row_heights=[h for _, h in TIMELINE_ROWS],
    )
    t = [round(row[0] - t0, DIGITS) for row in rows]
    for i in range(3):
        fig.add_trace(
            go.Scatter(
                x=t,
                y=_column(rows, 3 + i),
                name=f"J{i + 1} measured",
                line={"color": JOINT_COLORS[i]},
            ),
            1,
            1,
        )
    for i in range(3):
        ct = [round(tc - t0, DIGITS) for tc, _ in c.commanded]
        cq = [round(math.degrees(q[i]), DIGITS) for _, q in c.commanded]
        fig.add_trace(
            go.Scatter(
                x=ct,
                y=cq,
                name=f"J{i + 1} commanded",
                mode="lines",
                line_shape="hv",
                line={"color": JOINT_COLORS[i], "dash": "dash", "width": 1},
            ),
            1,
            1,
        )
    fig.add_trace(
        go.Scatter(
            x=t, y=_column(rows, 16), name="magnet to goal (tracking)", line={"color": "#8c564b"}
        ),
        2,
        1,
    )
    fig.add_trace(
        go.Scatter(
            x=t,
            y=_column(rows, 17),
            name="magnet to target (intercept)",
            line={"color": "#e377c2", "width": 2},
        ),
        2,
        1,
    )
    fig.add_trace(
        go.Scatter(
            x=t, y=_column(rows, 1), name="arm state", line_shape="hv", line={"color": "#17becf"}
        ),
        3,
        1,
    )
    fig.add_trace(
        go.Scatter(
            x=t, y=_column(rows, 2), name="magnet", line_shape="hv", line={"color": "#9467bd"}
        ),
        4,
        1,
    )
    fig.update_yaxes(categoryorder="array", categoryarray=[a.name for a in ArmState], row=3)
    fig.update_yaxes(categoryorder="array", categoryarray=[m.name for m in MagnetState], row=4)
    if log.mission:
        fig.add_trace(
            go.Scatter(
                x=[m[0] for m in log.mission],
                y=[m[1] for m in log.mission],
                line_shape="hv",
                name="mission item (MISSION_CURRENT)",
                mode="lines+markers",
                hovertext=[f"item {seq} of {total}" for _, seq, total in log.mission],
                line={"color": "#7f7f7f"},
            ),
            5,
            1,
        )
    if log.modes:
        top = max((m[1] for m in log.mission), default=0)
        fig.add_trace(
            go.Scatter(
                x=[m[0] for m in log.modes],
                y=[top + 1] * len(log.modes),
                mode="markers+text",
                text=[m[1] for m in log.modes],
                textposition="top right",
                hovertext=[
                    f"mode {name}, {'armed' if armed else 'disarmed'}"
                    for _, name, armed in log.modes
                ],
                name="autopilot mode (HEARTBEAT)",
                marker={"symbol": "line-ns-open", "size": 14, "color": "#bcbd22"},
                cliponaxis=False,
            ),
            5,
            1,
        )
        fig.update_yaxes(range=[-0.5, top + 3], row=5, col=1)
    fig.add_trace(
        go.Scatter(
            x=t,
            y=_column(rows, 18),
            name="refusals (replayed core)",
            line_shape="hv",
            line={"color": "#d62728"},
        ),
        6,
        1,
    )
    if log.arm_refusals.series:
        s = log.arm_refusals.series
        fig.add_trace(
            go.Scatter(
                x=[p[0] for p in s],
                y=[p[1] for p in s],
                line_shape="hv",
                name="refusals (recorded arm's status)",
                line={"color": "#ff9896", "dash": "dot"},
            ),
            6,
            1,
        )
    for kind, (color, symbol) in MARKER_STYLE.items():
        moments = [m for m in c.markers if m.kind == kind]
        if moments:
            fig.add_trace(
                go.Scatter(
                    x=[m.time_s - t0 for m in moments],
                    y=[kind] * len(moments),
                    mode="markers",
                    name=kind,
                    hovertext=[textwrap.shorten(m.text, 120) for m in moments],
                    hoverinfo="x+text",
                    marker={"color": color, "symbol": symbol, "size": 9},
                ),
                7,
                1,
            )
    if log.texts:
        fig.add_trace(
            go.Scatter(
                x=[x.time_s for x in log.texts],
                y=["message"] * len(log.texts),
                mode="markers",
                name="message (STATUSTEXT)",
                hovertext=[
                    f"{x.sender[0]}/{x.sender[1]} {x.severity}: {x.text}" for x in log.texts
                ],
                hoverinfo="x+text",
                marker={"color": "#7f7f7f", "symbol": "square", "size": 7},
            ),
            7,
            1,
        )
    for row, (title, _) in enumerate(TIMELINE_ROWS, start=1):
        fig.update_yaxes(title_text=title, title_font_size=11, row=row, col=1)
    fig.update_xaxes(title_text="time since the flight's start (s)", row=len(TIMELINE_ROWS))
    title = "flight timeline" if result.same else "flight timeline - DIFFERS from the recording"
    fig.update_layout(
        title=title,
        height=1100,
        hovermode="x",
        margin={"l": 80, "r": 20},
        legend={"x": 1.01, "y": 1.0, "font": {"size": 10}},
    )
    return fig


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


def attitude_figure(c: ReviewCollector) -> Any:
    """Roll and pitch as sent, as the live filter had them, and the RTS smoother of the same
    samples (the reference), with the filter's error against it (deg, vehicle time)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    fig = make_subplots(
        rows=2, cols=1, shared_xaxes=True, row_heights=[2, 1], vertical_spacing=0.04
    )
    if len(c.attitude) >= 3:
        a = np.array(c.attitude)
        fc = controller_settings(c.config).attitude_filter
        keep = _thin(len(a))
        t = (a[:, 0] - a[0, 0])[keep].astype(np.float32)  # plotly sends arrays as binary
        for col, name, color in ((1, "roll", "#1f77b4"), (2, "pitch", "#ff7f0e")):
            ref = rts_reference(
                a[:, 0], a[:, col], fc.roll_pitch_accel_std_rad_s2, fc.roll_pitch_std_rad
            )[keep]
            sent = np.degrees(a[keep, col]).astype(np.float32)
            filtered = np.degrees(a[keep, col + 2]).astype(np.float32)
            ref = np.degrees(ref).astype(np.float32)
            fig.add_trace(
                go.Scatter(
                    x=t,
                    y=sent,
                    mode="markers",
                    name=f"{name} as sent",
                    marker={"size": 3, "color": color, "opacity": 0.4},
                ),
                1,
                1,
            )
            fig.add_trace(
                go.Scatter(
                    x=t,
                    y=filtered,
                    name=f"{name} filtered (live filter)",
                    line={"color": color, "width": 1},
                ),
                1,
                1,
            )
            fig.add_trace(
                go.Scatter(
                    x=t,
                    y=ref,
                    name=f"{name} RTS reference",
                    line={"color": "black", "dash": "dash", "width": 1},
                ),
                1,
                1,
            )
            fig.add_trace(
                go.Scatter(
                    x=t,
                    y=filtered - ref,
                    name=f"{name} filter - reference",
                    line={"color": color, "width": 1},
                ),
                2,
                1,
            )
    else:
        fig.add_annotation(
            text="no attitude in this log",
            showarrow=False,
            x=0.5,
            y=0.5,
            xref="paper",
            yref="paper",
        )
    fig.update_yaxes(title_text="angle (deg)", row=1)
    fig.update_yaxes(title_text="error (deg)", row=2)
    fig.update_xaxes(title_text="vehicle time since the first sample (s)", row=2)
    fig.update_layout(
        title="vehicle attitude: as sent, filtered, and the RTS smoother as reference",
        height=600,
        hovermode="x",
    )
    return fig


def poses_figure(c: ReviewCollector, t0: float) -> Any:
    """The arm (measured, and its goal) in the work region's side view (x forward, z down) at
    each command and refusal, the first ``MAX_POSES``."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    arm, region = c.config.to_arm_model(), c.config.to_work_region()
    moments = [m for m in c.markers if m.kind in ("command", "refusal") and m.joints_rad]
    moments = moments[:MAX_POSES]
    cols = min(4, max(1, len(moments)))
    rows = max(1, math.ceil(len(moments) / cols))
    titles = [textwrap.shorten(f"{m.time_s - t0:.1f} s: {m.text}", 60) for m in moments]
    fig = make_subplots(
        rows=rows,
        cols=cols,
        subplot_titles=titles or ["no command or refusal"],
        horizontal_spacing=0.04,
        vertical_spacing=0.12,
    )
    span = arm.a1 + arm.a2 + arm.a3
    for k, m in enumerate(moments):
        r, col = k // cols + 1, k % cols + 1
        for boxes, color in ((region.allowed, ALLOWED_COLOR), (region.keep_out, KEEP_OUT_COLOR)):
            for box in boxes:
                fig.add_shape(
                    type="rect",
                    x0=box.lo[0],
                    x1=box.hi[0],
                    y0=box.lo[2],
                    y1=box.hi[2],
                    line={"color": color},
                    row=r,
                    col=col,
                )
        for q, dash, label in ((m.joints_rad, "solid", "measured"), (m.goal_rad, "dot", "goal")):
            if q is None or any(math.isnan(v) for v in q):
                continue
            p = forward(arm, q)
            fig.add_trace(
                go.Scatter(
                    x=[0.0, p.joint2[0], p.joint3[0], p.end_effector[0]],
                    y=[0.0, p.joint2[2], p.joint3[2], p.end_effector[2]],
                    mode="lines+markers",
                    name=label,
                    showlegend=k == 0,
                    legendgroup=label,
                    line={"dash": dash, "color": "#1f77b4" if label == "measured" else "gray"},
                ),
                r,
                col,
            )
        fig.update_xaxes(range=[-span, span], row=r, col=col)
        fig.update_yaxes(
            range=[span + arm.d1, -0.05], scaleanchor=f"x{k + 1 if k else ''}", row=r, col=col
        )
    fig.update_annotations(font_size=10)
    fig.update_layout(
        title="the arm in its work region (side view, x forward, z down; "
        f"{ALLOWED_COLOR}: allowed, {KEEP_OUT_COLOR}: keep out)",
        height=330 * rows + 80,
    )
    return fig
