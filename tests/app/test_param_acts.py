"""When a parameter acts, observed on a running process and checked against the docs.

Each parameter is set (through the process's own table, as a PARAM_SET does) on a process
started from a file; what the running process then uses (the core's settings, the MAVLink
component's, the board link's and the recorder's) either changed at once or did not; a process
started from the saved file must use the new value. docs/configuration.md's "acts" column must
say what was observed.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import pytest

from payload_ctrl.app.ports import Endpoints
from payload_ctrl.app.process import PayloadProcess
from payload_ctrl.board.link import BoardLink
from payload_ctrl.config import load_config
from payload_ctrl.config.params import ParamDef, param_defs
from payload_ctrl.mavlink.ids import MAV_PARAM_TYPE_REAL32
from payload_ctrl.tools.demo import free_udp_port

DOC = Path(__file__).resolve().parents[2] / "docs" / "configuration.md"
ROW = re.compile(r"^\| `([A-Z0-9_]+)` \| \w+ \| [^|]* \| `[^`]+` \| (at once|next start) \|$")


def in_use(process: PayloadProcess) -> tuple[Any, ...]:
    """Everything a running process takes from its configuration."""
    link = process.board
    assert isinstance(link, BoardLink) and process.recorder is not None
    return (
        process.core.settings,
        process.component.config,
        (link.baud, link.status_timeout_s, link.backoff_s, link.backoff_max_s),
        process.recorder._interval_s,
    )


def start(path: Path, folder: Path) -> PayloadProcess:
    return PayloadProcess(
        load_config(path),
        path,
        Endpoints(f"udpin:127.0.0.1:{free_udp_port()}", "loop://", folder / "rec"),
    )


def candidates(d: ParamDef, current: float) -> list[float]:
    """Values to try for ``d``, nearest to ``current`` first (one is accepted as a whole)."""
    if d.param_type != MAV_PARAM_TYPE_REAL32:
        span = [current + k for k in (1, -1, 2, -2, 5, -5)]
        return [v for v in [*span, d.min_value, d.max_value] if math.isfinite(v)]
    step = (d.max_value - d.min_value) / 50.0
    return [current + step, current - step, current + 10 * step, current - 10 * step]


def documented_acts() -> dict[str, str]:
    """Parameter name -> the docs' "acts" column."""
    acts = {}
    for line in DOC.read_text(encoding="utf-8").splitlines():
        m = re.match(
            r"^\| `([A-Z0-9_]+)` \| \w+ \| [^|]* \| `[^`]+` \| (at once|next start) \|$", line
        )
        if m:
            acts[m.group(1)] = m.group(2)
    return acts


@pytest.mark.parametrize("d", param_defs(), ids=lambda d: d.name)
def test_each_parameter_acts_when_the_docs_say(d: ParamDef, tmp_path: Path):
    path = tmp_path / "payload-ctrl.toml"
    path.write_text("# the user's file\n[log]\njson_lines = false\n", encoding="utf-8")
    process = start(path, tmp_path)
    try:
        before = in_use(process)
        current = process.params.get(d.name)
        for value in candidates(d, current):
            accepted, _, _ = process.params.set(d.name, value)
            if accepted:
                break
        else:
            pytest.fail(f"no candidate value accepted for {d.name}")
        at_once = in_use(process) != before
    finally:
        process.close()
    restarted = start(path, tmp_path)
    try:
        assert in_use(restarted) != before, f"{d.name} = {value} did not act after a restart"
    finally:
        restarted.close()
    observed = "at once" if at_once else "next start"
    assert documented_acts().get(d.name) == observed, f"{d.name} acts {observed}"
