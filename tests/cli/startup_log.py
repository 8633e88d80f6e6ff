"""A started controller's log read until its arm state shows, then the process stopped."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import time

from payload_ctrl.tools.demo import stop_process

STARTED = "arm BOOTING"
"""The controller's first arm-state line: it is up and has tried its board."""


def log_after_start(proc: subprocess.Popen[str], linger_s: float = 0.0) -> str:
    """Everything ``proc`` (its stderr a pipe) writes until ``STARTED`` and ``linger_s`` (s) on,
    then after SIGTERM to its exit; 30 s at most before the signal.

    The pipe is read with ``os.read``, not ``readline``: lines that arrive in one chunk would
    wait in the text wrapper's buffer unseen by ``select``, and the wait run to its end."""
    assert proc.stderr is not None
    fd = proc.stderr.fileno()
    log = bytearray()
    deadline = time.monotonic() + 30.0
    try:
        while (left := deadline - time.monotonic()) > 0.0:
            if not select.select([fd], [], [], min(0.5, left))[0]:
                continue
            chunk = os.read(fd, 65536)
            if not chunk:
                break  # it exited
            log += chunk
            if STARTED.encode() in log:
                deadline = min(deadline, time.monotonic() + linger_s)
        proc.send_signal(signal.SIGTERM)
        _, rest = proc.communicate(timeout=10)
    finally:
        stop_process(proc)
    return log.decode(errors="replace") + rest
