"""Whether files can be written where they are asked for: probed (a temporary file made and
removed), nothing left behind."""

from __future__ import annotations

import tempfile
from pathlib import Path

from payload_ctrl.errors import InvalidInputError


def probe_directory(directory: Path) -> str | None:
    """Why a file cannot be made in ``directory``, or None when one can (made and removed)."""
    if not directory.is_dir():
        return f"{directory} is not a directory" if directory.exists() else f"no {directory}"
    try:
        with tempfile.NamedTemporaryFile(dir=directory, prefix=".payload-ctrl-probe-"):
            pass
    except OSError as exc:
        return f"cannot write in {directory} ({exc.strerror or exc})"
    return None


def check_output_stem(text: str) -> str:
    """``text`` unchanged when ``STEM.tlog`` and ``STEM.board`` can be written there ('' is no
    recording), else InvalidInputError saying why."""
    if text:
        why = probe_directory(Path(text).parent)
        if why is not None:
            raise InvalidInputError(f"cannot record at {text!r}: {why}")
    return text
