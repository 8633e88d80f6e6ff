"""MAVProxy 1.8.75's own ``ftp`` module, unmodified, on the arm's component: ``ftp list``,
``ftp get`` (burst reads) and ``ftp crc`` against ``ftp crclocal`` of what it got."""

import json
import re
import time
from pathlib import Path

import pytest

from payload_ctrl.app.wiring import metadata_of
from payload_ctrl.mavlink.ftp import ftp_crc32
from tests.clients.mavproxy_session import MavproxySession
from tests.clients.system import arm_system

pytestmark = pytest.mark.slow


def test_mavproxy_lists_gets_and_checks_the_metadata_files(tmp_path: Path):
    served = metadata_of(50).tree.files
    with arm_system(tmp_path) as arm:
        mp = MavproxySession(arm.pymavlink_url, tmp_path, ("ftp",))
        try:
            mp.loaded("ftp")
            mp.send("set target_system 1")
            mp.send("set target_component 50")
            mp.run("ftp list metadata", "Listing metadata")
            for name in (
                "events.json",
                "events.json.xz",
                "general.json",
                "parameters.json",
                "parameters.json.xz",
            ):
                size = len(served[f"metadata/{name}"])
                mp.expect(f"{name}\t{size}")
            mp.expect("Total size")
            got = tmp_path / "parameters.json"
            wrote = mp.run(f"ftp get metadata/parameters.json {got}", "Wrote", timeout_s=20.0)
            assert f"Wrote {len(served['metadata/parameters.json'])} bytes" in wrote
            # MAVProxy drops its file object after saying so, without closing it: wait for the
            # last bytes to reach the disk
            deadline = time.monotonic() + 5.0
            while got.stat().st_size < len(served["metadata/parameters.json"]):
                assert time.monotonic() < deadline, got.stat().st_size
                time.sleep(0.05)
            assert got.read_bytes() == served["metadata/parameters.json"]
            assert json.loads(got.read_bytes())["version"] == 3
            remote = mp.run("ftp crc metadata/parameters.json", "crc: ")
            local = mp.run(f"ftp crclocal {got}", "crclocal: ")
            crc = f"0x{ftp_crc32(got.read_bytes()):08x}"
            assert re.findall(r"0x[0-9a-f]{8}", remote + local) == [crc, crc], (remote, local)
            mp.run("ftp get metadata/nothing.json", "open failed")
        finally:
            mp.close()
