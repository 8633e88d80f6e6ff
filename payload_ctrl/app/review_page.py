"""The review's one HTML page: flight info, the summary, the interactive figures, each command
with its answer, the messages, the mission and mode timeline and the moments that matter.

One self-contained file: plotly.js is inlined once (no network on a field laptop), the figures
are plotly's JSON, the CSV is linked beside it (``arm_state.csv``, relative: the folder moves as
one). The page's own script marks how many figures the browser drew (``data-plots`` on the body;
the tests read it in headless Chromium).
"""

from __future__ import annotations

import html
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from payload_ctrl.config.dump import dump_toml

if TYPE_CHECKING:
    from payload_ctrl.app.replay_result import ReplayResult
    from payload_ctrl.app.review import ReviewCollector
    from payload_ctrl.app.review_log import FlightLog

MAX_ROWS = 2000
"""Rows of one table at most (the first ones; the page says how many were left out)."""
STYLE = """
body { font-family: sans-serif; margin: 1.5em; max-width: 1400px; }
table { border-collapse: collapse; margin-bottom: 1em; }
th, td { border: 1px solid #ccc; padding: 2px 8px; text-align: left; font-size: 0.85em;
         vertical-align: top; }
th { background: #f4f4f4; }
.same { color: #176917; } .differs { color: #b00; }
tr.refusal td, tr.bad td { color: #b00; } tr.divergence td { font-weight: bold; }
tr.sev-WARNING td, tr.sev-ERROR td, tr.sev-CRITICAL td, tr.sev-ALERT td,
tr.sev-EMERGENCY td { color: #b00; }
.scroll { max-height: 28em; overflow-y: auto; display: inline-block; }
nav a { margin-right: 1em; }
"""


def _table(
    table_id: str,
    head: tuple[str, ...],
    rows: Sequence[Sequence[str]],
    classes: list[str] | None = None,
) -> str:
    """A table of escaped cells, scrolling, at most ``MAX_ROWS`` rows."""
    e = html.escape
    shown = rows[:MAX_ROWS]
    cls = classes or [""] * len(shown)
    body = "".join(
        f"<tr class='{c}'>" + "".join(f"<td>{e(v)}</td>" for v in row) + "</tr>"
        for row, c in zip(shown, cls, strict=False)
    )
    more = f"<p>{len(rows) - MAX_ROWS} more rows not shown</p>" if len(rows) > MAX_ROWS else ""
    if not rows:
        return f"<p id='{table_id}'>none in this log</p>"
    header = "".join(f"<th>{e(h)}</th>" for h in head)
    return f"<div class='scroll'><table id='{table_id}'><tr>{header}</tr>{body}</table></div>{more}"


def _rows(facts: dict[str, Any]) -> str:
    """``<tr>`` rows of a two-column table: key, value (escaped)."""
    e = html.escape
    return "".join(f"<tr><th>{e(k)}</th><td>{e(str(v))}</td></tr>" for k, v in facts.items())


def _ids(ids: tuple[int, int] | None) -> str:
    return "-" if ids is None else f"{ids[0]}/{ids[1]}"


def flight_info(
    c: ReviewCollector, result: ReplayResult, log: FlightLog, stem: Path
) -> dict[str, str]:
    """Who flew and when: date, autopilot, firmware, ids, the arm's configuration."""
    start = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(result.start_unix_s))
    ap = log.autopilot
    mav = c.config.mavlink
    return {
        "log": str(stem.name),
        "date": start,
        "duration": f"{result.duration_s:.1f} s",
        "autopilot": (
            f"{ap['autopilot']} on a {ap['vehicle']}, ids {ap['ids']}, {ap['mavlink']}"
            if "autopilot" in ap
            else "no autopilot HEARTBEAT in the log"
        ),
        "firmware": ap.get("firmware", "no AUTOPILOT_VERSION in the log"),
        "autopilot board": ap.get("board", "-"),
        "the arm's ids (recorded)": ", ".join(_ids(i) for i in result.own_ids) or "none",
        "the arm's configuration (replayed)": (
            f"sysid {mav.sysid}{' (the autopilot' + chr(39) + 's)' if not mav.sysid else ''}, "
            f"compid {mav.compid}; every key below"
        ),
    }


def command_rows(log: FlightLog) -> tuple[list[tuple[str, ...]], list[str]]:
    """One row per command: time, from, to, command, params, sends, answer, by whom, after."""
    rows: list[tuple[str, ...]] = []
    classes: list[str] = []
    for r in log.commands.rows:
        params = ", ".join(f"{p:g}" for p in r.params)
        after = "-" if r.answer_s is None else f"{(r.answer_s - r.time_s) * 1000:.0f} ms"
        rows.append(
            (
                f"{r.time_s:.2f}",
                _ids(r.sender),
                _ids(r.target),
                r.name,
                params,
                str(r.sends),
                r.answer,
                _ids(r.answered_by),
                after,
            )
        )
        classes.append("" if r.result == 0 else "bad")
    return rows, classes


def page_html(
    stem: Path,
    facts: dict[str, str],
    c: ReviewCollector,
    result: ReplayResult,
    log: FlightLog,
    figures: dict[str, Any],
) -> str:
    """The whole page; ``figures``: plotly figures by their element id."""
    from plotly.offline import get_plotlyjs

    e = html.escape
    info = flight_info(c, result, log, stem)
    first = result.first_divergence or {}
    t0 = result.start_s
    plots = "".join(
        fig.to_html(
            full_html=False,
            include_plotlyjs=False,
            div_id=name,
            config={"scrollZoom": True, "displaylogo": False},
        )
        for name, fig in figures.items()
    )
    arm = set(result.own_ids)
    texts = [
        (x.time_s, _ids(x.sender) + (" (arm)" if x.sender in arm else ""), x.severity, x.text)
        for x in log.texts
    ]
    if result.emulated_board:  # a what-if: the arm's messages are the replayed core's
        texts += [(t - t0, "replayed arm", sev, text) for t, sev, text in c.texts]
    texts.sort(key=lambda x: x[0])
    text_rows = [(f"{t:.2f}", who, sev, text) for t, who, sev, text in texts]
    modes = [
        (f"{t:.2f}", "mode", f"{name} ({'armed' if armed else 'disarmed'})")
        for t, name, armed in log.modes
    ]
    items = [(f"{t:.2f}", "mission item", f"{seq} of {total}") for t, seq, total in log.mission]
    reached = [(f"{t:.2f}", "item reached", str(seq)) for t, seq in log.reached]
    timeline = sorted(modes + items + reached, key=lambda r: float(r[0]))
    markers = sorted(c.markers, key=lambda m: m.time_s)
    commands, command_classes = command_rows(log)
    verdict_class = "same" if result.same else "differs"
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>flight review: {e(stem.name)}</title>
<style>{STYLE}</style>
<script>{get_plotlyjs()}</script>
</head><body>
<h1>flight review: {e(stem.name)}</h1>
<p id="verdict" class="{verdict_class}"><b>{e(facts["verdict"])}</b></p>
<nav><a href="#timeline">timeline</a><a href="#commands">commands</a>
<a href="#messages">messages</a><a href="#mission">mission and modes</a>
<a href="#attitude">attitude</a><a href="#poses">poses</a>
<a href="arm_state.csv">arm_state.csv</a></nav>
<h2>flight</h2><table id="flight-info">{_rows(info)}</table>
<details><summary>the arm's configuration (TOML)</summary>
<pre id="configuration">{e(dump_toml(c.config, comments=False))}</pre></details>
<h2>summary</h2><table id="summary">{_rows(facts)}</table>
{f"<h2>first difference</h2><table id='first-difference'>{_rows(first)}</table>" if first else ""}
<h2>figures</h2>
<p>Drag to zoom (the timeline's rows zoom together), double-click to zoom out, hover for
values; the legend hides and shows a series.</p>
{plots}
<h2 id="commands-title">commands and their answers</h2>
{
        _table(
            "commands",
            (
                "time (s)",
                "from",
                "to",
                "command",
                "params 1-7",
                "sends",
                "answer",
                "answered by",
                "after",
            ),
            commands,
            command_classes,
        )
    }
<h2>messages (STATUSTEXT)</h2>
{
        _table(
            "messages",
            ("time (s)", "from", "severity", "text"),
            text_rows,
            [f"sev-{sev}" for _, _, sev, _ in texts],
        )
    }
<h2>mission and modes</h2>
{_table("mission", ("time (s)", "what", "value"), timeline)}
<h2>moments the replay marked</h2>
{
        _table(
            "events",
            ("time (s)", "kind", "what"),
            [(f"{m.time_s - t0:.2f}", m.kind, m.text) for m in markers],
            [m.kind for m in markers],
        )
    }
<p>The arm's state at 10 Hz: <a id="csv" href="arm_state.csv">arm_state.csv</a> (beside this
page).</p>
<script>
// how many figures the browser drew (checked by the tests in headless Chromium)
window.addEventListener("load", () => {{
  const drawn = [...document.querySelectorAll(".js-plotly-plot")]
    .filter(d => d.querySelector(".main-svg")).length;
  document.body.dataset.plots = String(drawn);
}});
</script>
</body></html>
"""
