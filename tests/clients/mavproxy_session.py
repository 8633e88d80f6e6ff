"""MAVProxy 1.8.75 headless, driven line by line through its stdin (tests only)."""

from __future__ import annotations

import queue
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

from pymavlink import mavutil

from tests.clients.system import ENV, ROOT

STARTUP_S = 30.0
"""How long MAVProxy may take to start and load its modules (s): a wait, not a bound."""


def _flight_modes() -> set[str]:
    """Every mode name pymavlink gives a vehicle: MAVProxy's prompt is one of them + ``"> "``."""
    names = {"MAV", "UNKNOWN", *mavutil.px4_map}
    for attr in dir(mavutil):
        table = getattr(mavutil, attr)
        if attr.startswith("mode_mapping_") and isinstance(table, dict):
            names.update(v for kv in table.items() for v in kv if isinstance(v, str))
    return names


TRAILING_PROMPTS = re.compile(
    "(?:(?:" + "|".join(sorted(map(re.escape, _flight_modes()), key=len, reverse=True)) + ")> )+$"
)
"""MAVProxy's input thread writes its prompt (``GUIDED> ``) whenever it waits for a line, so
under load it can land between a module's text and that text's newline (``print`` writes the
two apart): such prompts are not the line's."""


class MavproxySession:
    """``mavproxy.py --master URL`` with the given modules loaded; ``send`` a command line and
    ``expect`` a line of its output (a substring), in order."""

    def __init__(
        self, url: str, tmp: Path, modules: tuple[str, ...], extra: tuple[str, ...] = ()
    ) -> None:
        mavproxy = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))
        assert mavproxy, "MAVProxy is installed by the Makefile's set-up (make test)"
        cmd = "; ".join(f"module load {m}" for m in modules)
        self.proc = subprocess.Popen(
            [
                sys.executable, mavproxy, f"--master={url}", "--nowait", "--default-modules=",
                f"--state-basedir={tmp}", f"--cmd={cmd}", *extra,
            ],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, cwd=tmp, env=ENV,
        )  # fmt: skip
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(TRAILING_PROMPTS.sub("", line.rstrip("\n")))

    def send(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def expect(self, text: str, timeout_s: float = 10.0) -> str:
        """The first line from now on containing ``text`` (AssertionError after the timeout)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.05)
            except queue.Empty:
                continue
            self.seen.append(line)
            if text in line:
                return line
        raise AssertionError(f"no {text!r} within {timeout_s} s; last lines: {self.seen[-15:]}")

    def loaded(self, module: str) -> str:
        """Until MAVProxy says ``module`` is loaded: its start imports MAVProxy and the
        module, which took over 10 s on this machine at load average 15 (2 cores)."""
        return self.expect(f"Loaded module {module}", STARTUP_S)

    def run(self, line: str, text: str, timeout_s: float = 10.0) -> str:
        self.send(line)
        return self.expect(text, timeout_s)

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        self.proc.terminate()
        try:
            self.proc.wait(5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


__all__ = ["ROOT", "MavproxySession"]
