"""Replacing a file atomically: write a temporary file beside it, sync it, rename it over.

A reader (or a restart after a power cut) sees the old file or the new one, never half of one.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from pathlib import Path

NEW_FILE_MODE = 0o666
"""A new file's permission bits before the umask (as ``open`` creates files)."""
_TRIES = 100
"""Temporary names tried before giving up (each is 32 random bits: a clash is rare)."""


def write_text_atomic(path: str | os.PathLike[str], text: str, *, mode: int | None = None) -> None:
    """Replace the file at ``path`` with ``text`` (UTF-8) atomically.

    The temporary file is made in the target's directory (a rename does not cross file systems),
    flushed and fsync'ed before the rename, and the directory is fsync'ed after it.

    Parameters
    ----------
    mode
        The file's permission bits, whatever they were and whatever the umask (0o600 for the
        files of a secret: the temporary is created with no more than these, so the text is
        never readable by more). None: an existing file's bits are kept; a new file gets 0o666
        less the umask, as ``open`` would make it.

    Raises
    ------
    OSError
        The directory cannot be written; the old file is left as it was and no temporary remains.
    """
    target = Path(path)
    fd, tmp_path = _create_temporary(target, NEW_FILE_MODE if mode is None else mode)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as tmp:
            if mode is not None:
                os.fchmod(tmp.fileno(), mode)  # exactly these bits, whatever the umask took
            else:  # an existing file's bits; a new file's as created
                with contextlib.suppress(FileNotFoundError):
                    os.fchmod(tmp.fileno(), target.stat().st_mode & 0o7777)
            tmp.write(text)
            tmp.flush()
            os.fsync(tmp.fileno())
        os.replace(tmp_path, target)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    _fsync_dir(target.parent)


def _create_temporary(target: Path, mode: int) -> tuple[int, Path]:
    """A new, empty file ``.NAME.RANDOM.tmp`` beside ``target``, created with ``mode`` (less the
    umask) and opened for writing: its descriptor and path."""
    for _ in range(_TRIES):
        path = target.with_name(f".{target.name}.{secrets.token_hex(4)}.tmp")
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, mode)
        except FileExistsError:
            continue
        return fd, path
    raise FileExistsError(f"no free temporary name beside {target} after {_TRIES} tries")


def _fsync_dir(directory: Path) -> None:
    """Make a rename in ``directory`` durable where the platform lets a directory be opened."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems refuse fsync on a directory; the rename itself is done
    finally:
        os.close(fd)
