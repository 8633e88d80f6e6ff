"""Link failures are said at the default log level, with what to try (real processes)."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

from payload_ctrl.tools.demo import free_udp_port
from tests.cli.startup_log import log_after_start

PY = sys.executable


def test_a_board_that_does_not_open_is_said_not_left_booting(tmp_path: Path) -> None:
    missing = tmp_path / "ttyNOPE"
    argv = ["run", "--board", str(missing), "--log", ""]
    argv += ["--mavlink", f"udpin:127.0.0.1:{free_udp_port()}"]
    proc = subprocess.Popen(
        [PY, "-m", "payload_ctrl.cli", *argv],
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
    )
    # until the controller has started and tried the port a few times (backoff 0.5, 1 s)
    err = log_after_start(proc, linger_s=2.0)
    lines = [line for line in err.splitlines() if "cannot open" in line]
    assert len(lines) == 1, err  # said once, not at every retry
    assert "WARNING" in lines[0] and str(missing) in lines[0]
    assert "no such device: check the USB cable and board.url (--board)" in lines[0]


def test_a_mavlink_port_in_use_is_a_one_line_error_with_what_to_try() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        out = subprocess.run(
            [
                PY,
                "-m",
                "payload_ctrl.cli",
                "run",
                "--mavlink",
                f"udpin:127.0.0.1:{port}",
                "--board",
                "loop://",
                "--log",
                "",
            ],
            capture_output=True,
            text=True,
            timeout=30,
            check=False,
        )
    assert out.returncode == 2
    assert len(out.stderr.strip().splitlines()) == 1
    assert "Address already in use" in out.stderr
    assert "stop it or change mavlink.url (--mavlink)" in out.stderr
