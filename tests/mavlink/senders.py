"""Background helpers for the tests: an action repeated in a thread."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager


@contextmanager
def repeated(action: Callable[[], None], period_s: float) -> Iterator[None]:
    """Run ``action`` at once, then every ``period_s``, in a thread while the block runs."""
    stop = threading.Event()

    def run() -> None:
        action()
        while not stop.wait(period_s):
            action()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
