"""Generate the pymavlink module of the payload-ctrl dialect.

Usage::

    python -m mavlink_defs.generate            # writes mavlink_defs/generated/payload_ctrl.py
    python -m mavlink_defs.generate --output DIR

mavgen from the installed pymavlink, wire protocol 2.0 (mavgen's default, 1.0, silently drops every
message with an id above 255), language Python3, XML validated against mavgen's schema. mavgen
resolves ``<include>common.xml</include>`` relative to ``payload_ctrl.xml``, so the copies of
common.xml, standard.xml and minimal.xml kept next to it make generation work from an installed
package.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DEFS_DIR = Path(__file__).resolve().parent
"""Folder of the dialect XML and its includes."""
DIALECT_XML = DEFS_DIR / "payload_ctrl.xml"
"""The dialect's definition."""
GENERATED_DIR = DEFS_DIR / "generated"
"""Where the committed module lives."""
MODULE_NAME = "payload_ctrl"
"""Base name of the generated module (``payload_ctrl.py``)."""
UNVERSIONED = 2
"""The version mavgen gives an XML without a ``<version>`` element."""


def dialect_version(xml: Path = DIALECT_XML) -> int:
    """The ``<version>`` of a dialect XML (``UNVERSIONED`` when it has none).

    Raises
    ------
    ValueError
        If the element is not a whole number.
    """
    import xml.etree.ElementTree as ET

    node = ET.parse(xml).getroot().find("version")
    if node is None or node.text is None:
        return UNVERSIONED
    return int(node.text)


def generate(output_dir: Path = GENERATED_DIR) -> Path:
    """Run mavgen on the dialect and return the path of the generated module.

    Parameters
    ----------
    output_dir
        Folder to write ``payload_ctrl.py`` into (created if missing).

    Returns
    -------
    Path
        The generated ``payload_ctrl.py``.

    Raises
    ------
    RuntimeError
        If mavgen reports a failure (invalid XML, duplicate ids, ...).
    """
    from pymavlink.generator import mavgen, mavparse

    output_dir.mkdir(parents=True, exist_ok=True)
    target = output_dir / MODULE_NAME
    opts = mavgen.Opts(
        str(target),
        wire_protocol=mavparse.PROTOCOL_2_0,
        language="Python3",
        validate=True,
    )
    if not mavgen.mavgen(opts, [str(DIALECT_XML)]):
        raise RuntimeError(f"mavgen failed on {DIALECT_XML}")
    return output_dir / f"{MODULE_NAME}.py"


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: ``python -m mavlink_defs.generate [--output DIR]``."""
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=GENERATED_DIR, help="output folder")
    args = parser.parse_args(argv)
    path = generate(args.output)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
