"""Real file-system faults for the tests: a small tmpfs, remounted read-only or filled up.

chmod does not stop root, so a read-only directory is a tmpfs remounted ``ro`` (EROFS on every
write) and a full disk is a tmpfs of a few kB filled to the last block (ENOSPC). The tests that
need them are skipped where mounting is not allowed (not root, no CAP_SYS_ADMIN).
"""

from __future__ import annotations

import contextlib
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest


def _mount(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["mount", *args], check=False, capture_output=True, text=True)


@contextlib.contextmanager
def tmpfs(path: Path, size_kb: int = 256) -> Iterator[Path]:
    """A tmpfs of ``size_kb`` mounted at ``path`` (made if needed), unmounted afterwards."""
    path.mkdir(parents=True, exist_ok=True)
    done = _mount("-t", "tmpfs", "-o", f"size={size_kb}k,mode=0755", "tmpfs", str(path))
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False, capture_output=True)


def remount_read_only(path: Path) -> None:
    """Turn the tmpfs at ``path`` read-only, as a remount after a disk error does."""
    done = _mount("-o", "remount,ro", str(path))
    assert done.returncode == 0, done.stderr


def fill(path: Path) -> Path:
    """Fill the file system holding ``path`` to the last block; the filler file (delete it to
    make room again)."""
    filler = path / "filler"
    with open(filler, "wb", buffering=0) as f:
        try:
            while True:
                f.write(b"\0" * 512)
        except OSError:
            pass
    return filler
