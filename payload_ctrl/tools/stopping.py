"""A clean stop on SIGINT or SIGTERM for a process's main loop."""

from __future__ import annotations

import signal
from collections.abc import Callable


def stop_on_signals() -> Callable[[], bool]:
    """Install SIGINT and SIGTERM handlers that ask the loop to stop; returns the question
    ``stopping()`` the loop asks each turn (False until a signal came)."""
    asked = False

    def on_signal(signum: int, frame: object) -> None:
        nonlocal asked
        asked = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    return lambda: asked
