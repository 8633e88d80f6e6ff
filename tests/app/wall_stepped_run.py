"""The controller process (``PayloadProcess.run``, as ``payload-ctrl run``) whose wall clock steps
back an hour a while after it starts, as NTP or a GPS fix may do on a companion computer (tests).

    python -m tests.app.wall_stepped_run CONFIG BOARD STEM STEP_AFTER_S [MAVLINK_URL [STEP_S]]

Prints ``UP`` once the process is built, ``STEPPED`` when the wall clock has stepped (at the
first reading after ``STEP_AFTER_S`` of the monotonic clock); runs until killed or SIGTERM.
The MAVLink link is ``MAVLINK_URL`` (default: udpin on a free port), the step ``STEP_S``
(default back an hour).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from payload_ctrl.app.ports import AnchoredClock, Endpoints
from payload_ctrl.app.process import PayloadProcess
from payload_ctrl.config import load_config
from payload_ctrl.tools.demo import free_udp_port
from payload_ctrl.tools.stopping import stop_on_signals

STEP_S = -3600.0
"""How far the wall clock steps (s)."""


def main(argv: list[str]) -> None:
    config, board, stem, step_after_s = argv[:4]
    url = argv[4] if len(argv) > 4 else f"udpin:127.0.0.1:{free_udp_port()}"
    step_s = float(argv[5]) if len(argv) > 5 else STEP_S
    start = time.monotonic()
    stepped = False

    def wall() -> float:
        nonlocal stepped
        if not stepped and time.monotonic() - start >= float(step_after_s):
            stepped = True
            print("STEPPED", flush=True)
        return time.time() + (step_s if stepped else 0.0)

    endpoints = Endpoints(url, board, Path(stem))
    process = PayloadProcess(
        load_config(Path(config)), None, endpoints, clock=AnchoredClock(wall), wall=wall
    )
    print("UP", flush=True)
    process.run(stop_on_signals())


if __name__ == "__main__":
    main(sys.argv[1:])
