"""MAVSDK 4.1, unmodified, learning the arm by itself: its parameter and events metadata by the
component metadata protocol, its files by MAVLink FTP, and its events, also through a relay
that loses 20 % of packets each way."""

import json
import math
import re
import subprocess
import sys
import threading
import time
from pathlib import Path
from queue import Empty, Queue
from typing import Any

import pytest

from tests.clients.system import ENV, ROOT, arm_system, run_client

pytestmark = pytest.mark.slow

EVENT_LOSS_SEED = 10
"""The relay's seed: its draws for the EVENT stream (``10:down:410``) lose the first EVENT and
pass the second, so the board fault's event is lost once and arrives only when asked again."""
UNIT_SUFFIXES = {"m": "_m", "deg": "_deg", "s": "_s", "Hz": "_hz", "rpm": "_rpm"}
"""The dump's own rule ("Units are in the key names: _m metres, _deg degrees, _s seconds, _hz
hertz, _rpm revolutions a minute")."""
_RANGE = re.compile(r"\[(-?[\d.e+-]+) <= value <= (-?[\d.e+-]+)\]")
_CHOICES = re.compile(r"\[one of: ([^\]]+)\]")


def config_dump_comments() -> dict[tuple[str, str], str]:
    """``payload-ctrl config --dump`` (the real command): the comment of each key, by (table,
    key), sub-keys of an array of tables (``#   lo: ...``) included."""
    dump = subprocess.run(
        [sys.executable, "-m", "payload_ctrl.cli", "config", "--dump"],
        cwd=ROOT, env=ENV, capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    comments: dict[tuple[str, str], str] = {}
    table, pending = "", ""
    subkeys: dict[str, str] = {}
    for line in dump.splitlines():
        header = re.match(r"^\[\[?([a-z0-9_.]+)\]\]?$", line)
        sub = re.match(r"^#   ([a-z_]+): (.*)$", line)
        key = re.match(r"^([a-z0-9_]+) = ", line)
        if header:
            table = header.group(1)
            for name, text in subkeys.items():
                comments[(table, name)] = text
            subkeys = {}
        elif sub:
            subkeys[sub.group(1)] = sub.group(2)
        elif line.startswith("# "):
            pending = line[2:]
        elif key:
            comments.setdefault((table, key.group(1)), pending)
    return comments


def dump_comment(comments: dict[tuple[str, str], str], key: str) -> tuple[str, str]:
    """(leaf key, its dump comment) of a parameter's dotted configuration key."""
    path = re.sub(r"\[\d+\]", "", key)
    table, leaf = path.rsplit(".", 1)
    return leaf, comments[(table, leaf)]


def steps_of(done: subprocess.CompletedProcess[str]) -> dict[str, list[dict[str, Any]]]:
    steps = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    assert done.returncode == 0, (done.returncode, steps, done.stderr[-2000:])
    assert steps and steps[-1]["step"] == "end", steps
    by_step: dict[str, list[dict[str, Any]]] = {}
    for step in steps:
        by_step.setdefault(step["step"], []).append(step)
    return by_step


def test_mavsdk_reads_the_parameter_metadata_and_it_matches_the_dump_and_the_live_list(
    tmp_path: Path,
):
    with arm_system(tmp_path) as arm:
        done = run_client(
            "tests.clients.mavsdk_meta_client", "--url", arm.mavsdk_url, "metadata", timeout_s=90
        )
    steps = steps_of(done)
    meta = {s["kind"]: s for s in steps["metadata"]}
    assert meta["PARAMETER"]["result"] == "SUCCESS", meta
    parameters = meta["PARAMETER"]["json"]["parameters"]
    live = steps["params"][0]
    # the metadata is the live list: the same names, each of the type it travels as
    assert {p["name"] for p in parameters} == set(live["ints"]) | set(live["floats"])
    for p in parameters:
        assert p["type"] == ("Int32" if p["name"] in live["ints"] else "Float"), p
    comments = config_dump_comments()
    print(f"\n{'parameter':16} {'units':8} {'min':>10} {'max':>10}  live value")
    for p in parameters:
        setting = re.search(r"Setting ([a-z0-9_.\[\]]+)[;.]", p["longDesc"])
        assert setting, p
        key = setting.group(1)
        leaf, comment = dump_comment(comments, key)
        value = live["ints"].get(p["name"], live["floats"].get(p["name"]))
        print(f"{p['name']:16} {p['units']:8} {p['min']:>10} {p['max']:>10}  {value}")
        choices = _CHOICES.search(comment)
        if choices:
            numbers = [float(c) for c in choices.group(1).split(", ")]
            assert [v["value"] for v in p["values"]] == numbers, (p, comment)
            assert (p["min"], p["max"]) == (min(numbers), max(numbers))
        else:
            bounds = _RANGE.search(comment)
            assert bounds, comment
            lo, hi = (float(x) for x in bounds.groups())
            assert (p["min"], p["max"]) == (lo, hi), (p, comment)
        if p["units"]:
            assert f"({p['units']})" in comment or leaf.endswith(UNIT_SUFFIXES[p["units"]]), p
        else:
            assert not any(leaf.endswith(s) for s in UNIT_SUFFIXES.values()), (p, comment)
        assert p["min"] <= value <= p["max"]
        assert math.isclose(value, p["default"], rel_tol=1e-6, abs_tol=1e-9)  # shipped defaults
    assert meta["EVENTS"]["result"] == "SUCCESS"
    events = meta["EVENTS"]["json"]["components"]["160"]["event_groups"]["default"]["events"]
    assert {e["name"] for e in events.values()} >= {"board_fault", "magnet_on", "control_taken"}
    # FTP: the folder listed, each file downloaded by burst, the same as its CRC32 says
    assert steps["list"][0]["entries"] == [
        "events.json",
        "events.json.xz",
        "general.json",
        "parameters.json",
        "parameters.json.xz",
    ]
    downloads = {d["name"]: d for d in steps["download"]}
    assert all(d["result"] == "SUCCESS" and d["crc_identical"] is True for d in downloads.values())
    assert json.loads(downloads["parameters.json"]["text"]) == meta["PARAMETER"]["json"]
    general = json.loads(downloads["general.json"]["text"])
    assert [t["type"] for t in general["metadataTypes"]] == [1, 4]
    # the general file names the xz files; MAVSDK took (and inflated) those
    assert all(t["uri"].endswith(".json.xz") for t in general["metadataTypes"])


def _reader(proc: subprocess.Popen[str], lines: "Queue[dict[str, Any]]") -> None:
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.startswith("{"):
            lines.put(json.loads(line))


def _wait_step(lines: "Queue[dict[str, Any]]", step: str, timeout_s: float, **match: Any):
    deadline = time.monotonic() + timeout_s
    seen = []
    while time.monotonic() < deadline:
        try:
            got = lines.get(timeout=max(0.01, deadline - time.monotonic()))
        except Empty:
            break
        seen.append(got)
        if got["step"] == step and all(got.get(k) == v for k, v in match.items()):
            return got
    raise AssertionError(f"no {step} {match} within {timeout_s} s; saw {seen}")


def test_a_board_fault_event_lost_by_the_relay_is_asked_again_and_arrives_with_its_text(
    tmp_path: Path,
):
    with arm_system(tmp_path, loss=0.2, seed=EVENT_LOSS_SEED) as arm:
        proc = subprocess.Popen(
            [sys.executable, "-m", "tests.clients.mavsdk_meta_client", "--url", arm.mavsdk_url,
             "events"],
            cwd=ROOT, env=ENV, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        lines: Queue[dict[str, Any]] = Queue()
        threading.Thread(target=_reader, args=(proc, lines), daemon=True).start()
        try:
            ready = _wait_step(lines, "ready", 90.0)
            assert ready["events_metadata"], ready
            _wait_step(lines, "listening", 10.0)
            time.sleep(2.0)  # a CURRENT_EVENT_SEQUENCE or two through the relay
            arm.board.set_servo_fault(1, silent=True)  # servo 2 stops answering
            event = _wait_step(lines, "event", 20.0, name="board_fault")
            arm.board.set_servo_fault(1, silent=False)
        finally:
            assert proc.stdin is not None
            proc.stdin.close()
            proc.wait(timeout=20)
    assert event["message"] == "Board fault (servo 2): the arm holds still", event
    assert event["compid"] == 50 and event["log_level"] == "ERROR"
    assert event["namespace"] == "payload_ctrl"
    assert arm.lost.get("down EVENT", 0) >= 1, arm.lost  # the first sending was lost
