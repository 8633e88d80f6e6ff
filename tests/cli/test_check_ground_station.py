"""``payload-ctrl check``'s ground-station line against a real MAVProxy: a ground station that
answers the arm's TIMESYNC has received the arm's messages; one that only is heard is said to be
unproven, with what to do."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from payload_ctrl.app.preflight import CheckVerdict, MavlinkObservation, judge_mavlink
from payload_ctrl.config import load_config
from payload_ctrl.tools.demo import free_udp_port, stop_process
from tests.cli.test_check import check

PY = sys.executable


def test_mavproxy_with_system_time_answers_the_arms_timesync(tmp_path: Path) -> None:
    mavproxy = shutil.which("mavproxy.py", path=str(Path(PY).parent))
    assert mavproxy, "MAVProxy is installed by the Makefile's set-up (make test)"
    port = free_udp_port()
    router = subprocess.Popen(
        [
            PY, mavproxy, f"--master=udpin:127.0.0.1:{port}",
            "--daemon", "--non-interactive", "--nowait", "--default-modules=",
            "--cmd=set target_system 1; module load system_time", f"--state-basedir={tmp_path}",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=tmp_path,
    )  # fmt: skip
    try:
        _, doc = check("--mavlink", f"udpout:127.0.0.1:{port}", "--board", "loop://", listen_s=4)
    finally:
        stop_process(router)
    row = next(f for f in doc["findings"] if f["check"] == "ground station")
    assert row["verdict"] == "pass", row
    assert (
        row["detail"]
        == "GCS sysid [255] answered the arm's TIMESYNC: it receives the arm's messages"
    )


def test_a_ground_station_only_heard_is_unproven_and_the_hint_says_why() -> None:
    seen = MavlinkObservation("udpin:127.0.0.1:14560", listened_s=3.0)
    seen.autopilots[1] = (2, 3, 0)
    seen.attitudes[1] = 150
    seen.ground_stations.add(255)
    row = next(f for f in judge_mavlink(seen, load_config(None)) if f.check == "ground station")
    assert row.verdict is CheckVerdict.SKIP
    assert "reception of the arm's messages not proven: it answered no TIMESYNC" in row.detail
    assert "`module load system_time`" in row.todo and "ignores MAVLink PING" in row.todo
