"""The dialect where MAVLink tools look for it: ``payload-ctrl dialect --install``, then
pymavlink's mavlogdump.py and mavutil decode the arm's messages by name (not UNKNOWN_54101), in
mavlogdump's verbose mode (the one that names enum values) and as CSV (docs/mavlink.md,
"mavlogdump")."""

import csv
import shutil
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from payload_ctrl.mavlink.adapter import MavlinkCodec
from payload_ctrl.mavlink.messages import ArmStatusOut, StatusTextOut
from payload_ctrl.tools.dialect import install, installed, pymavlink_dialect_dirs
from payload_ctrl.vectors import NAN3
from tests.clients.system import ENV
from tests.settings import recorder

JOINTS = (0.25, -0.5, 1.0)
"""Joint angles (rad) exact in float32."""
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A recording as the process writes it: two statuses (unknown joints, then known ones)
    and a chunked text."""
    stem = tmp_path_factory.mktemp("rec") / "run"
    codec = MavlinkCodec(1, 50)
    log = recorder(stem)
    status = ArmStatusOut(1, 1, 2, 1, NAN3, NAN3, NAN3, 0.0, 0, 0, 0, 5, 65535, 0, 0, 0)
    known = ArmStatusOut(2, 1, 2, 1, JOINTS, JOINTS, (0.1, 0.0, 0.25), 0.5, 3, 0, 0, 5, 65535,
                         0, 0, 0)  # fmt: skip
    for k, message in enumerate((status, known)):
        log.mavlink(time.time() + k, codec.encode(message))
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


def test_mavlogdump_verbose_names_the_arms_fields_and_enums(recording):
    """--verbose converts fields in rad to degrees with math.degrees, which fails on an array
    (pymavlink 2.4.50: "TypeError: must be real number, not list"): the arrays in rad carry no
    units attribute, and the dump runs to the end."""
    install()
    dumped = mavlogdump(
        "--dialect", "payload_ctrl", "--verbose", "--types", "PAYLOAD_ARM_STATUS", str(recording)
    )
    assert dumped.count("PAYLOAD_ARM_STATUS (id=54101)") == 2
    assert "arm_state: 1 (PAYLOAD_ARM_STATE_PARKED)" in dumped
    assert "magnet_state: 2 (PAYLOAD_MAGNET_STATE_ON)" in dumped
    assert f"joints: {list(JOINTS)}" in dumped and "phi_c: 0.5rad" in dumped


def test_no_array_field_of_the_dialect_is_in_radians():
    """The rule that keeps --verbose working: a units attribute that mavutil converts by
    math.degrees ("rad", "rad/s", "rad/s/s") never on an array (units are not part of the
    CRC_EXTRA: dropping them changed no packet, tests/mavlink/test_adapter.py's vectors)."""
    tree = ET.parse(ROOT / "mavlink_defs" / "payload_ctrl.xml")
    bad = [
        f.get("name")
        for f in tree.iter("field")
        if "[" in (f.get("type") or "") and (f.get("units") or "").startswith("rad")
    ]
    assert bad == []


def test_mavlogdump_csv_is_aligned_with_a_separator_not_in_its_arrays(recording):
    """mavlogdump writes an array as Python's list text, commas and all, unquoted: with its
    default ',' each of the three float[3] fields adds two columns. With ';' (docs/mavlink.md)
    every row has the header's columns."""
    install()
    args = ["--dialect", "payload_ctrl", "--format", "csv", "--types", "PAYLOAD_ARM_STATUS"]
    header, *rows = list(csv.reader(mavlogdump(*args, str(recording)).splitlines()))
    assert {len(r) for r in rows} == {len(header) + 6}  # pymavlink's: misaligned
    dumped = mavlogdump(*args, "--csv_sep", ";", str(recording)).splitlines()
    header, *rows = list(csv.reader(dumped, delimiter=";"))
    assert len(rows) == 2 and all(len(r) == len(header) for r in rows)
    known = dict(zip(header, rows[1], strict=True))
    assert known["PAYLOAD_ARM_STATUS.joints"] == str(list(JOINTS))
    assert known["PAYLOAD_ARM_STATUS.refusal_count"] == "3"
    assert known["PAYLOAD_ARM_STATUS.phi_c"] == "0.5"
