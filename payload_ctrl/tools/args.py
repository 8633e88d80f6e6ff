"""The command lines' parser and argument types: every flag is checked here, when it is parsed.

``Parser`` is the one ``argparse.ArgumentParser`` every command line of the project uses (no
abbreviated long options, a one-line error, exit status 2). Each factory returns an argparse
``type``: it turns the text into the value or raises ``argparse.ArgumentTypeError`` with why, and
argparse names the flag (``argument --top-z: ...``) and exits 2 through the parser. Checks that
touch the file system only probe (a temporary file made and removed); nothing is left behind.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

from payload_ctrl.app.writable import check_output_stem, probe_directory
from payload_ctrl.errors import InvalidInputError
from payload_ctrl.mavlink.url import check_mavlink_url
from payload_ctrl.vectors import Vec3

PLOT_SUFFIXES = (".png", ".svg", ".pdf")
"""Picture formats the plots are written in (matplotlib's Agg, SVG and PDF back ends)."""
EXIT_BAD_INPUT = 2
"""Exit status of a command line refused (argparse's own)."""


class Parser(argparse.ArgumentParser):
    """argparse as the project's command lines use it: a long option only by its whole name
    (``allow_abbrev`` off: ``--rol 5`` is refused, never taken as ``--roll 5``), and an error as
    one line ``PROG: error: WHY`` with exit status 2 (argparse's usage block left out)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs["allow_abbrev"] = False
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _bounds_text(lo: float, hi: float, open_lo: bool, open_hi: bool, unit: str) -> str:
    left = "<" if open_lo else "<="
    right = "<" if open_hi else "<="
    return f"{lo:g} {left} value {right} {hi:g}{' ' + unit if unit else ''}"


def finite_float(text: str) -> float:
    """A finite float from text, else ValueError saying why."""
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{text!r} is not a finite number")
    return value


def number(
    lo: float = -math.inf,
    hi: float = math.inf,
    unit: str = "",
    *,
    open_lo: bool = False,
    open_hi: bool = False,
) -> Callable[[str], float]:
    """A finite number within ``lo..hi`` (bounds excluded where ``open_*``)."""

    def parse(text: str) -> float:
        try:
            value = finite_float(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        below = value <= lo if open_lo else value < lo
        above = value >= hi if open_hi else value > hi
        if below or above:
            raise argparse.ArgumentTypeError(
                f"{text} is outside {_bounds_text(lo, hi, open_lo, open_hi, unit)}"
            )
        return value

    parse.__name__ = "number"
    return parse


def vector3(what: str, lo: float = -math.inf, hi: float = math.inf) -> Callable[[str], Vec3]:
    """Three comma-separated finite numbers ``what`` (e.g. ``x,y,z in metres``), each in range."""
    parse_three = numbers(3, what, lo, hi)

    def parse(text: str) -> Vec3:
        a, b, c = parse_three(text)
        return (a, b, c)

    parse.__name__ = "vector3"
    return parse


def numbers(
    count: int, what: str, lo: float = -math.inf, hi: float = math.inf
) -> Callable[[str], tuple[float, ...]]:
    """``count`` comma-separated finite numbers ``what`` (e.g. ``north,east in metres``), each
    within ``lo..hi``."""
    each = number(lo, hi)
    names = ("one", "two", "three", "four")

    def parse(text: str) -> tuple[float, ...]:
        parts = text.split(",")
        if len(parts) != count:
            raise argparse.ArgumentTypeError(f"{text!r} must be {names[count - 1]} numbers {what}")
        try:
            return tuple(each(p.strip()) for p in parts)
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentTypeError(f"{text!r}: {exc} ({what})") from None

    parse.__name__ = "numbers"
    return parse


def whole_number(lo: int, hi: int, what: str) -> Callable[[str], int]:
    """A whole number within ``lo..hi`` (decimal digits only), ``what`` naming it."""

    def parse(text: str) -> int:
        value = int(text) if text.isascii() and text.isdigit() else None
        if value is None or not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what} of {lo}-{hi}")
        return value

    parse.__name__ = "whole_number"
    return parse


def output_file(suffixes: tuple[str, ...]) -> Callable[[str], Path]:
    """A file that can be written, of one of ``suffixes`` (the directory must exist)."""

    def parse(text: str) -> Path:
        path = Path(text)
        if path.suffix.lower() not in suffixes:
            raise argparse.ArgumentTypeError(
                f"{text!r}: unsupported format {path.suffix or '(none)'!r}"
                f" (use {', '.join(suffixes)})"
            )
        return writable_file(text)

    parse.__name__ = "output_file"
    return parse


def writable_file(text: str) -> Path:
    """A file that can be written: not a directory, in a directory that exists and is writable."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a directory")
    why = probe_directory(path.parent)
    if why is not None:
        raise argparse.ArgumentTypeError(why)
    return path


def output_directory(text: str) -> Path:
    """A directory that exists and is writable, or can be made (its nearest parent is)."""
    path = Path(text)
    existing = path
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if existing == path:
        why = probe_directory(path)
    elif not existing.is_dir():
        why = f"{existing} is not a directory"
    else:
        try:  # make the missing part and take it away again
            made = Path(tempfile.mkdtemp(dir=existing, prefix=".payload-ctrl-probe-"))
            os.rmdir(made)
            why = None
        except OSError as exc:
            why = f"cannot make a directory in {existing} ({exc.strerror or exc})"
    if why is not None:
        raise argparse.ArgumentTypeError(why)
    return path


def output_stem(text: str) -> str:
    """A recording stem whose directory is writable, or '' for none."""
    try:
        return check_output_stem(text)
    except InvalidInputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def readable_file(text: str) -> Path:
    """A file that exists and can be read."""
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"no file {text!r}")
    try:
        with open(path, "rb"):
            pass
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"cannot read {text!r} ({exc.strerror or exc})") from None
    return path


def recording_stem(text: str) -> Path:
    """A recording: a folder of them, or ``STEM`` with ``STEM.tlog`` present (``STEM.board``
    may be missing: an autopilot's own log); ``STEM.tlog`` or ``STEM.board`` name it too."""
    path = Path(text)
    if path.is_dir():
        return path
    stem = path.with_suffix("") if path.suffix in (".tlog", ".board") else path
    if not stem.with_suffix(".tlog").is_file():
        raise argparse.ArgumentTypeError(f"no recording at {stem.with_suffix('.tlog')}")
    return stem


def mavlink_url(text: str) -> str:
    """A pymavlink connection string (``payload_ctrl.mavlink.url``)."""
    try:
        return check_mavlink_url(text)
    except InvalidInputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def board_url(text: str) -> str:
    """A serial device path or a pyserial URL of a scheme pyserial has (``loop://``, ...)."""
    try:
        return check_board_url(text)
    except InvalidInputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def check_board_url(text: str) -> str:
    """``text`` unchanged when it is a device path or a pyserial URL it knows, else
    InvalidInputError saying why."""
    if not text or text != text.strip() or any(ord(c) < 32 for c in text):
        raise InvalidInputError(f"{text!r} is empty or holds spaces or control characters")
    scheme, sep, _ = text.partition("://")
    if sep:
        known = False
        with contextlib.suppress(ImportError, ValueError):
            known = importlib.util.find_spec(f"serial.urlhandler.protocol_{scheme}") is not None
        if not known or not scheme.isidentifier():
            raise InvalidInputError(
                f"{text!r}: pyserial has no {scheme!r} URLs (a device path, loop://, socket://,"
                " rfc2217://, spy://, ...)"
            )
    return text


def add_link_arguments(parser: argparse.ArgumentParser, listen_default_s: float) -> None:
    """``--board``, ``--mavlink`` (over the configuration's) and ``--listen-s``."""
    parser.add_argument("--board", metavar="URL", type=board_url, help="board serial device")
    parser.add_argument("--mavlink", metavar="URL", type=mavlink_url, help="MAVLink link")
    parser.add_argument(
        "--listen-s",
        type=number(0.5, 60.0, "s"),
        default=listen_default_s,
        help="how long to listen to MAVLink (s)",
    )
