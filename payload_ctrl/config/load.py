"""Reading the configuration: a TOML file or text over the defaults, each value checked.

A file overrides only what it names; a list of boxes given in the file replaces the default list
as a whole. Values are parsed by their field's type (an integer where a float is wanted is taken;
a table where a section is wanted is merged into it); an unknown key, a wrong type or a value out
of range is refused with ``"<dotted.key>: <reason>"`` (:class:`payload_ctrl.errors.ConfigError`),
and the whole :class:`~payload_ctrl.config.Config` is checked when it is made.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from payload_ctrl.config.dump import DUMP_FIRST_LINE, DUMP_LAST_LINE
from payload_ctrl.config.rules import (
    error,
    hints,
    is_boxes,
    is_section,
    scalar_refusal,
    type_name,
)
from payload_ctrl.config.schema import BoxConfig, Config, default_config
from payload_ctrl.vectors import Vec3


def load_config(path: str | os.PathLike[str] | None) -> Config:
    """The configuration in the TOML file at ``path`` over the defaults; the defaults when None.

    Raises
    ------
    ConfigError
        The file cannot be read, is not TOML, or a value is refused (the message names the key).
    """
    if path is None:
        return default_config()
    try:
        data = Path(path).read_bytes()
    except OSError as err:
        raise error(os.fspath(path), f"cannot read ({err.strerror or err})") from None
    source = os.fspath(path)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise error(source, "not UTF-8 text") from None
    table = parse_toml(text, source)
    if not table:
        raise error(source, "sets no setting (empty or cut short?); without --config the"
                     " defaults apply")  # fmt: skip
    lines = text.splitlines()
    if lines and lines[0] == DUMP_FIRST_LINE and DUMP_LAST_LINE not in lines:
        raise error(source, f"cut short: a dump ends with the line {DUMP_LAST_LINE!r}")
    return config_from_mapping(table)


def parse_toml(text: str, source: str = "<text>") -> dict[str, Any]:
    """The TOML table of ``text``; ConfigError naming ``source`` when it is not valid TOML."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise error(source, f"not valid TOML ({err})") from None
    except RecursionError:
        raise error(source, "not valid TOML (nested too deeply)") from None


def load_config_text(text: str, source: str = "<text>", base: Config | None = None) -> Config:
    """The configuration in TOML ``text`` over ``base`` (the defaults when None); ``source``
    names it in errors."""
    return config_from_mapping(parse_toml(text, source), base)


def config_from_mapping(table: Mapping[str, object], base: Config | None = None) -> Config:
    """The configuration of a parsed TOML table over ``base`` (the defaults when None)."""
    result = _merge(base if base is not None else default_config(), table, "")
    assert isinstance(result, Config)
    return result


def _merge(base: object, table: object, prefix: str) -> object:
    """``base`` (a section dataclass) with the keys of ``table`` applied, parsed by field type."""
    cls = type(base)
    where = prefix.rstrip(".") or "the file"
    if not isinstance(table, Mapping):
        raise error(where, f"expected a table, got {type_name(table)}")
    types = hints(cls)
    changes: dict[str, object] = {}
    for name, raw in table.items():
        key = f"{prefix}{name}"
        if name not in types:
            known = ", ".join(f.name for f in fields(base))  # type: ignore[arg-type]
            raise error(key, f"unknown key (known here: {known})")
        hint = types[name]
        if is_section(hint):
            changes[name] = _merge(getattr(base, name), raw, f"{key}.")
        elif is_boxes(hint):
            changes[name] = _parse_boxes(raw, key)
        elif hint == Vec3:
            changes[name] = _parse_vec3(raw, key)
        else:
            changes[name] = _parse_scalar(raw, hint, key)
    return replace(base, **changes) if changes else base  # type: ignore[type-var]


def _parse_scalar(raw: object, hint: Any, key: str) -> object:
    if hint is float and isinstance(raw, int) and not isinstance(raw, bool):
        try:
            return float(raw)
        except OverflowError:
            raise error(key, f"{raw} is not a finite number") from None
    why = scalar_refusal(raw, hint, None)
    if why:
        raise error(key, why)
    return raw


def _parse_vec3(raw: object, key: str) -> Vec3:
    if not isinstance(raw, list) or len(raw) != 3:
        got = f"{len(raw)} items" if isinstance(raw, list) else type_name(raw)
        raise error(key, f"expected an array of 3 numbers, got {got}")
    x, y, z = (_parse_scalar(v, float, f"{key}[{i}]") for i, v in enumerate(raw))
    assert isinstance(x, float) and isinstance(y, float) and isinstance(z, float)
    return (x, y, z)


def _parse_boxes(raw: object, key: str) -> tuple[BoxConfig, ...]:
    if not isinstance(raw, list):
        raise error(key, f"expected an array of tables, got {type_name(raw)}")
    boxes = []
    for i, item in enumerate(raw):
        item_key = f"{key}[{i}]"
        if not isinstance(item, Mapping):
            raise error(item_key, f"expected a table, got {type_name(item)}")
        for needed in ("lo", "hi"):
            if needed not in item:
                raise error(f"{item_key}.{needed}", "missing")
        box = _merge(BoxConfig(), item, f"{item_key}.")
        assert isinstance(box, BoxConfig)
        boxes.append(box)
    return tuple(boxes)
