"""The dialect where MAVLink tools look for it: ``payload-ctrl dialect --install``, then
pymavlink's mavlogdump.py and mavutil decode the arm's messages by name (not UNKNOWN_54101)."""

import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from payload_ctrl.mavlink.adapter import MavlinkCodec
from payload_ctrl.mavlink.messages import ArmStatusOut, StatusTextOut
from payload_ctrl.tools.dialect import install, installed, pymavlink_dialect_dirs
from payload_ctrl.vectors import NAN3
from tests.clients.system import ENV
from tests.settings import recorder


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A recording as the process writes it: two statuses and a chunked text."""
    stem = tmp_path_factory.mktemp("rec") / "run"
    codec = MavlinkCodec(1, 50)
    log = recorder(stem)
    status = ArmStatusOut(1, 1, 2, 1, NAN3, NAN3, NAN3, 0.0, 0, 0, 0, 5, 65535, 0, 0, 0)
    for k in range(2):
        log.mavlink(time.time() + k, codec.encode(status))
    log.mavlink(time.time() + 2, codec.encode(StatusTextOut(4, "x" * 50, 7, 0)))
    log.close()
    return stem.with_suffix(".tlog")


def mavlogdump(*args: str) -> str:
    tool = shutil.which("mavlogdump.py", path=str(Path(sys.executable).parent))
    assert tool, "mavlogdump.py comes with pymavlink"
    done = subprocess.run(
        [sys.executable, tool, *args], capture_output=True, text=True, env=ENV, check=True
    )
    return done.stdout


def test_install_puts_the_dialect_where_pymavlink_looks(tmp_path):
    assert install() == [d / "payload_ctrl.py" for d in pymavlink_dialect_dirs()]
    assert all(installed(d) for d in pymavlink_dialect_dirs())
    done = subprocess.run(
        [sys.executable, "-m", "payload_ctrl.cli", "dialect"],
        capture_output=True, text=True, env=ENV, check=True,
    )  # fmt: skip
    assert "not installed" not in done.stdout and "--dialect payload_ctrl" in done.stdout


def test_mavlogdump_decodes_the_recording_with_the_dialect(recording):
    install()
    assert "UNKNOWN_54101" in mavlogdump(str(recording))  # its default dialect: unknown
    dumped = mavlogdump(
        "--dialect", "payload_ctrl", "--types", "PAYLOAD_ARM_STATUS", str(recording)
    )
    lines = [line for line in dumped.splitlines() if "PAYLOAD_ARM_STATUS" in line]
    assert len(lines) == 2 and "arm_state : 1" in lines[0] and "magnet_state : 2" in lines[0]


def test_mavutil_decodes_with_mavlink_dialect_set(recording):
    install()
    script = (
        "import sys; from pymavlink import mavutil\n"
        "log = mavutil.mavlink_connection(sys.argv[1])\n"
        "m = log.recv_match(type='PAYLOAD_ARM_STATUS')\n"
        "print(m.get_type(), m.magnet_state)\n"
    )
    env = {**ENV, "MAVLINK_DIALECT": "payload_ctrl", "MAVLINK20": "1"}
    done = subprocess.run(
        [sys.executable, "-c", script, str(recording)],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    assert done.stdout.split() == ["PAYLOAD_ARM_STATUS", "2"], done.stderr
