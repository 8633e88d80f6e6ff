"""Preflight: is this vehicle ready for the arm? Read-only checks of the configuration, the board,
the MAVLink link, the recording directory and the signing key.

What is judged is pure (``judge_*`` take what was observed and return ``Finding`` s); what is
observed is gathered by ``observe_board`` and ``observe_mavlink``, which only listen, apart from
one board PING and one INFO_REQUEST (the board answers with a STATUS and an INFO and changes
nothing), the HEARTBEAT every MAVLink component sends so that routers learn its route, and, once
a ground station is heard, a TIMESYNC a second (its answer proves it receives us). Nothing
moves, the magnet is not touched, no stream rate is requested and nothing is written. Beside a
running controller that holds the board (``controllers_holding``), ``service`` asks that
controller over MAVLink instead of opening the board's port or its MAVLink port.
"""

from payload_ctrl.app.preflight.board import (
    BoardObservation,
    RunningController,
    controllers_holding,
    judge_board,
    observe_board,
)
from payload_ctrl.app.preflight.files import judge_files, judge_signing_key
from payload_ctrl.app.preflight.findings import CheckVerdict, Finding, exit_status
from payload_ctrl.app.preflight.mavlink import (
    MavlinkListener,
    MavlinkObservation,
    judge_mavlink,
    observe_mavlink,
    vehicle_armed,
)

__all__ = [
    "BoardObservation",
    "CheckVerdict",
    "Finding",
    "MavlinkListener",
    "MavlinkObservation",
    "RunningController",
    "controllers_holding",
    "exit_status",
    "judge_board",
    "judge_files",
    "judge_mavlink",
    "judge_signing_key",
    "observe_board",
    "observe_mavlink",
    "vehicle_armed",
]
