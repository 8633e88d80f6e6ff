"""The signing key as ``payload-ctrl run`` and ``config --dump`` meet it (real processes): a key
others can change is refused, one others can read is warned about, a missing one is said to be
missing, and the files written beside the key are 0600."""

from __future__ import annotations

import stat
import subprocess
import sys
from pathlib import Path

import pytest

from payload_ctrl.mavlink.signing import timestamp_path
from payload_ctrl.tools.demo import free_udp_port
from tests.cli.startup_log import log_after_start

PY = sys.executable
KEY_TEXT = "ab" * 32 + "\n"


def key_config(folder: Path, key: Path) -> Path:
    path = folder / "payload-ctrl.toml"
    path.write_text(f'[mavlink]\nsigning_key_file = "{key}"\n')
    return path


def run_argv(config: Path) -> list[str]:
    return [PY, "-m", "payload_ctrl.cli", "run", "--config", str(config), "--board", "loop://",
            "--mavlink", f"udpin:127.0.0.1:{free_udp_port()}", "--log", ""]  # fmt: skip


def refused_start(config: Path) -> str:
    """``run`` on ``config``, expected to refuse to start: its one line on stderr."""
    done = subprocess.run(run_argv(config), capture_output=True, text=True, timeout=30, check=False)
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.splitlines()
    return line


@pytest.mark.parametrize("mode", [0o666, 0o620], ids=lambda m: f"{m:04o}")
def test_run_refuses_a_key_others_can_write_naming_its_mode_and_the_fix(
    tmp_path: Path, mode: int
) -> None:
    """Before: a world-writable key ran silently."""
    key = tmp_path / "mavlink.key"
    key.write_text(KEY_TEXT)
    key.chmod(mode)
    line = refused_start(key_config(tmp_path, key))
    assert line.startswith(f"payload-ctrl run: error: signing key file {key} has mode {mode:04o} (")
    assert line.endswith(f"others can change it; fix: chmod 600 {key}")
    assert not timestamp_path(key).exists()  # nothing written


def test_run_says_a_missing_key_is_missing_not_to_check_the_usb_cable(tmp_path: Path) -> None:
    """Before: "...: No such file or directory; no such device: check the USB cable and
    mavlink.url (--mavlink)" (the MAVLink port's advice, for any error with an OSError cause)."""
    key = tmp_path / "absent.key"
    line = refused_start(key_config(tmp_path, key))
    assert line.startswith(
        f"payload-ctrl run: error: signing key file {key}: No such file or directory; fix: create"
        " it (64 hex characters or 32 bytes, mode 600"
    )
    assert "USB" not in line and "mavlink.url" not in line.partition("fix:")[0]


def test_run_warns_of_a_key_others_can_read_and_writes_its_timestamp_0600(tmp_path: Path) -> None:
    """Before: no warning, and ``key.timestamp`` was created 0644."""
    key = tmp_path / "mavlink.key"
    key.write_text(KEY_TEXT)
    key.chmod(0o644)
    proc = subprocess.Popen(run_argv(key_config(tmp_path, key)), stderr=subprocess.PIPE, text=True)
    err = log_after_start(proc)
    assert proc.returncode == 0, err
    warnings = [line for line in err.splitlines() if "signing key file" in line]
    assert len(warnings) == 1 and "WARNING" in warnings[0], err
    assert warnings[0].endswith(
        f"{key} has mode 0644 (group- and world-readable): others can read it; fix: chmod 600 {key}"
    )
    assert stat.S_IMODE(timestamp_path(key).stat().st_mode) == 0o600


def dump(config: Path) -> subprocess.CompletedProcess[str]:
    argv = [PY, "-m", "payload_ctrl.cli", "config", "--dump", "--config", str(config)]
    return subprocess.run(argv, capture_output=True, text=True, timeout=30, check=False)


def test_config_dump_fails_on_a_key_run_would_refuse(tmp_path: Path) -> None:
    """Before: ``config --dump`` of a file naming a missing key printed it and exited 0."""
    key = tmp_path / "absent.key"
    done = dump(key_config(tmp_path, key))
    assert done.returncode == 2
    assert done.stdout == ""
    assert done.stderr == (
        f"error: signing key file {key}: No such file or directory; fix: create it (64 hex"
        " characters or 32 bytes, mode 600: docs/operations.md, Signing) or correct"
        " mavlink.signing_key_file\n"
    )
    key.write_text(KEY_TEXT)
    key.chmod(0o600)
    done = dump(key_config(tmp_path, key))
    assert (done.returncode, done.stderr) == (0, "")
    assert f'signing_key_file = "{key}"' in done.stdout
    key.chmod(0o644)  # used, with a warning
    done = dump(key_config(tmp_path, key))
    assert done.returncode == 0 and done.stdout
    assert done.stderr == (
        f"warning: signing key file {key} has mode 0644 (group- and world-readable): others can"
        f" read it; fix: chmod 600 {key}\n"
    )
