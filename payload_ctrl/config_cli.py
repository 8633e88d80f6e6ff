"""``payload-ctrl config --dump [--config FILE]``: print the effective configuration as TOML.

The output is the defaults with the file's values over them, every key with its comment; it loads
back to the same configuration, so it is also a starting point for a configuration file::

    payload-ctrl config --dump > payload-ctrl.toml
"""

from __future__ import annotations

import sys

from payload_ctrl.config import dump_toml, load_config
from payload_ctrl.errors import ConfigError

EXIT_OK = 0
EXIT_CONFIG_ERROR = 2
"""Exit status when the configuration is refused (the usual "bad usage" status)."""


def config_dump_main(path: str | None) -> int:
    """Print the effective configuration (defaults when ``path`` is None) to standard output.

    A refused file prints one line ``error: <key>: <reason>`` to standard error and returns 2;
    nothing is printed to standard output then.

    Returns
    -------
    int
        The process exit status: 0, or 2 when the configuration is refused.
    """
    try:
        config = load_config(path)
    except ConfigError as err:
        one_line = " ".join(str(err).split())
        print(f"error: {one_line}", file=sys.stderr)
        return EXIT_CONFIG_ERROR
    sys.stdout.write(dump_toml(config))
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(config_dump_main(sys.argv[1] if len(sys.argv) > 1 else None))
