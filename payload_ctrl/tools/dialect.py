"""``payload-ctrl dialect``: where MAVLink tools find the payload-ctrl dialect.

``payload-ctrl dialect`` prints the dialect XML and its version, the generated module and whether
pymavlink's dialect folders hold it (and the version of an older copy there); ``payload-ctrl
dialect --install`` copies the generated module and the XML into the installed pymavlink's
``dialects/v20`` and ``dialects/v10`` folders, so that ``--dialect payload_ctrl`` (mavlogdump.py,
mavproxy.py) and ``MAVLINK_DIALECT=payload_ctrl`` (mavutil) decode the arm's messages. The copy is
this package's committed module (wire protocol 2.0 in both folders: the arm speaks MAVLink 2
only).

Exit status: 0 done (or installed), 2 pymavlink's folders cannot be written (one line on stderr).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path
from typing import TextIO

from mavlink_defs.generate import DIALECT_XML, GENERATED_DIR, MODULE_NAME, dialect_version

GENERATED_MODULE = GENERATED_DIR / f"{MODULE_NAME}.py"
"""The committed pymavlink module of the dialect."""


def pymavlink_dialect_dirs() -> list[Path]:
    """The installed pymavlink's dialect folders (MAVLink 2, then 1: tools pick by variable)."""
    import pymavlink.dialects.v10
    import pymavlink.dialects.v20

    return [
        Path(pymavlink.dialects.v20.__file__).parent,
        Path(pymavlink.dialects.v10.__file__).parent,
    ]


def installed(folder: Path) -> bool:
    """Whether ``folder`` holds this package's dialect module, byte for byte."""
    target = folder / GENERATED_MODULE.name
    return target.is_file() and target.read_bytes() == GENERATED_MODULE.read_bytes()


def _state(folder: Path) -> str:
    """Whether ``folder`` holds the dialect, and which version an older copy there is."""
    if installed(folder):
        return "installed"
    copy = folder / DIALECT_XML.name
    try:
        return f"not installed (it holds version {dialect_version(copy)})"
    except (OSError, ValueError, SyntaxError):  # no copy, or not a dialect XML
        return "not installed"


def install() -> list[Path]:
    """Copy the module and the XML into pymavlink's dialect folders; the modules written."""
    written = []
    for folder in pymavlink_dialect_dirs():
        shutil.copyfile(DIALECT_XML, folder / DIALECT_XML.name)
        shutil.copyfile(GENERATED_MODULE, folder / GENERATED_MODULE.name)
        written.append(folder / GENERATED_MODULE.name)
    return written


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--install",
        action="store_true",
        help="copy the dialect into pymavlink's folders (for --dialect payload_ctrl)",
    )


def run(args: argparse.Namespace, out: TextIO = sys.stdout) -> int:
    """Print where the dialect is (installing it first with ``--install``)."""
    if args.install:
        try:
            for path in install():
                print(f"installed {path}", file=out)
        except OSError as exc:
            print(f"payload-ctrl: error: cannot install the dialect: {exc}", file=sys.stderr)
            return 2
    print(f"xml {DIALECT_XML} (version {dialect_version()})", file=out)
    print(f"module {GENERATED_MODULE}", file=out)
    for folder in pymavlink_dialect_dirs():
        print(f"pymavlink {folder}: {_state(folder)}", file=out)
    print(f"use: --dialect {MODULE_NAME}  or  MAVLINK_DIALECT={MODULE_NAME}", file=out)
    return 0
