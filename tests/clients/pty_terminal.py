"""A program on a real pseudo-terminal, its screen read through a terminal emulator (pyte)."""

from __future__ import annotations

import fcntl
import os
import struct
import subprocess
import termios
import threading
import time
from collections.abc import Sequence

import pyte

from tests.clients.system import ENV, ROOT


class PtyTerminal:
    """Runs ``argv`` with a pty of ``cols`` x ``rows`` as its terminal; ``press`` keys and
    ``wait_for`` text on the screen as a person would see it."""

    def __init__(self, argv: Sequence[str], cols: int = 100, rows: int = 30) -> None:
        self.master, slave = os.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))
        self.proc = subprocess.Popen(
            list(argv), stdin=slave, stdout=slave, stderr=slave, cwd=ROOT,
            env={**ENV, "TERM": "xterm", "COLUMNS": str(cols), "LINES": str(rows)},
            start_new_session=True,
        )  # fmt: skip
        os.close(slave)
        self.screen = pyte.Screen(cols, rows)
        self.stream = pyte.ByteStream(self.screen)
        self.lock = threading.Lock()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        while True:
            try:
                data = os.read(self.master, 65536)
            except OSError:
                return
            if not data:
                return
            with self.lock:
                self.stream.feed(data)

    def text(self) -> str:
        with self.lock:
            return "\n".join(line.rstrip() for line in self.screen.display)

    def press(self, keys: str) -> None:
        os.write(self.master, keys.encode())

    def wait_for(self, text: str, timeout_s: float = 10.0) -> str:
        """The screen once it shows ``text`` (AssertionError with the screen after the timeout)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            screen = self.text()
            if text in screen:
                return screen
            time.sleep(0.05)
        raise AssertionError(f"no {text!r} on the screen:\n{self.text()}")

    def close(self) -> int:
        """Wait for the program to end (kill it after 5 s); its exit status. Idempotent."""
        if self.master < 0:
            return int(self.proc.returncode)
        if self.proc.poll() is None:
            os.write(self.master, b"Q")
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self.master)
        self.master = -1
        return int(self.proc.returncode)
