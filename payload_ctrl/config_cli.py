"""``payload-ctrl config --dump [--config FILE]``: print the effective configuration as TOML.

The output is the defaults with the file's values over them, every key with its comment; it loads
back to the same configuration, so it is also a starting point for a configuration file::

    payload-ctrl config --dump > payload-ctrl.toml

The file is checked as ``run`` checks it at start: every key, the links' URLs, the recording's
directory, and the signing key file it names (missing, unreadable, not a key, or others can
change it); so a file ``config --dump`` prints, ``run`` starts with. Without a file the defaults
are printed as they are (a starting point, wherever it runs).
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import time

from payload_ctrl.config import Config, dump_toml, load_config
from payload_ctrl.errors import PayloadCtrlError

EXIT_OK = 0
EXIT_CONFIG_ERROR = 2
"""Exit status when the configuration is refused (the usual "bad usage" status)."""


def config_dump_main(path: str | None) -> int:
    """Print the effective configuration (defaults when ``path`` is None) to standard output.

    A refused file prints one line ``error: <key>: <reason>`` to standard error and returns 2;
    nothing is printed to standard output then. So does an output that cannot be written
    (``error: standard output: <reason>``). A key file that others can read is one line
    ``warning: ...`` on standard error (the dump is printed).

    Returns
    -------
    int
        The process exit status: 0, or 2 when the configuration is refused or not written.
    """
    try:
        config = load_config(path)
        _check_as_run_does(config, recording=path is not None)
    except PayloadCtrlError as err:
        return _error(str(err))
    try:
        sys.stdout.write(dump_toml(config))
        sys.stdout.flush()
    except OSError as err:
        _discard_stdout()
        return _error(f"standard output: {err.strerror or err}")
    return EXIT_OK


def _check_as_run_does(config: Config, recording: bool) -> None:
    """Raise what ``run`` would refuse in ``config`` at start (the recording's directory only
    where ``recording``)."""
    from payload_ctrl.app.wiring import signing_config
    from payload_ctrl.tools.run import endpoints_of

    endpoints_of(config, None, None, None if recording else "")
    signing_config(
        config,
        time.time(),
        warn=lambda reason, fix: print(f"warning: {reason}; fix: {fix}", file=sys.stderr),
    )


def _error(text: str) -> int:
    one_line = " ".join(text.split())
    print(f"error: {one_line}", file=sys.stderr)
    return EXIT_CONFIG_ERROR


def _discard_stdout() -> None:
    """Point standard output at /dev/null: what is left in its buffer cannot fail again at
    exit (a second error, and exit status 120)."""
    with contextlib.suppress(OSError, ValueError, io.UnsupportedOperation):
        fd = sys.stdout.fileno()
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, fd)
        os.close(devnull)


if __name__ == "__main__":
    sys.exit(config_dump_main(sys.argv[1] if len(sys.argv) > 1 else None))
