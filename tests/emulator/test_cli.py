"""``python -m mcu_emulator`` as a process: the pty path first on stdout, faults from flags."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from mcu_emulator.__main__ import parser
from payload_ctrl.board.protocol import NO_POSITION
from payload_ctrl.board.reports import StatusReport
from tests.settings import board_link


def test_the_emulator_prints_its_pty_and_serves_a_link():
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mcu_emulator",
            "--start-parked",
            "--status-hz",
            "50",
            "--silent-servo",
            "2",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/pts/")
        link = board_link(path)
        statuses: list[StatusReport] = []
        end = time.monotonic() + 3.0
        while len(statuses) < 10 and time.monotonic() < end:
            statuses += [r for r in link.poll(time.monotonic()) if isinstance(r, StatusReport)]
            time.sleep(0.005)
        link.close()
        assert len(statuses) >= 10
        assert statuses[-1].servos[1].position_ticks == NO_POSITION
        assert statuses[-1].servos[0].position_ticks != NO_POSITION
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=5) == 0


@pytest.mark.parametrize(
    ("argv", "message"),
    [(["--drop-rate", "2"], "need a rate in 0..1"), (["--silent-servo", "4"], "servos are 1..3")],
)
def test_bad_flags_are_refused_with_a_message(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        parser().parse_args(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_without_a_c_compiler_the_emulator_says_so_and_exits(tmp_path):
    env = {
        "PATH": "/nonexistent",
        "CC": "no-such-cc",
        "XDG_CACHE_HOME": str(tmp_path),  # no cached build of the core either
        "HOME": str(tmp_path),
    }
    done = subprocess.run(
        [sys.executable, "-m", "mcu_emulator"],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert "python -m mcu_emulator: error: no C compiler 'no-such-cc'" in done.stderr
