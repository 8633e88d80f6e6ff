"""One setting by its dotted key: read it, set it (checked as a whole), list them all.

Keys are written ``section.table.key`` with ``[i]`` for list and vector items, e.g.
``region.allowed[0].lo[2]`` is the z minimum of the first allowed box.
"""

from __future__ import annotations

import re
from dataclasses import fields, is_dataclass, replace
from typing import Any

from payload_ctrl.config.rules import Rule, error, hints, is_boxes, is_section, rule_of
from payload_ctrl.config.schema import BoxConfig, Config
from payload_ctrl.vectors import Vec3

_SEGMENT = re.compile(r"^([a-z_0-9]+)((?:\[\d+\])*)$")
_INDEX = re.compile(r"\[(\d+)\]")


def _parse_key(key: str) -> list[str | int]:
    parts: list[str | int] = []
    for segment in key.split("."):
        m = _SEGMENT.match(segment)
        if not m:
            raise error(key, "not a configuration key")
        parts.append(m.group(1))
        parts.extend(int(i) for i in _INDEX.findall(m.group(2)))
    return parts


def config_value(config: Config, key: str) -> object:
    """The value at dotted ``key`` (e.g. ``"arm.j1.max_deg"``, ``"region.allowed[0].lo[2]"``).

    Raises
    ------
    ConfigError
        No such key.
    """
    value: object = config
    for part in _parse_key(key):
        try:
            if isinstance(part, int):
                if not isinstance(value, tuple):
                    raise LookupError
                value = value[part]
            else:
                if not is_dataclass(value) or part not in hints(type(value)):
                    raise LookupError
                value = getattr(value, part)
        except LookupError:
            raise error(key, "no such key") from None
    return value


def config_with(config: Config, key: str, value: object) -> Config:
    """A copy of ``config`` with the setting at ``key`` set to ``value``, checked as a whole.

    Raises
    ------
    ConfigError
        No such key, or the resulting configuration is refused (the message names the key).
    """
    config_value(config, key)  # the key exists
    parts = _parse_key(key)

    def put(node: object, rest: list[str | int]) -> object:
        if not rest:
            return value
        head, tail = rest[0], rest[1:]
        if isinstance(head, int):
            assert isinstance(node, tuple)
            items = list(node)
            items[head] = put(items[head], tail)
            return tuple(items)
        return replace(node, **{head: put(getattr(node, head), tail)})  # type: ignore[type-var]

    result = put(config, parts)
    assert isinstance(result, Config)
    return result


def config_items(config: Config) -> dict[str, object]:
    """Every setting as ``{dotted key: value}``, in file order (vectors whole, boxes by index).

    Handy to log the configuration in force or to list what differs between two of them.
    """
    items: dict[str, object] = {}

    def walk(node: object, prefix: str) -> None:
        types = hints(type(node))
        for f in fields(node):  # type: ignore[arg-type]
            value = getattr(node, f.name)
            key = f"{prefix}{f.name}"
            if is_section(types[f.name]):
                walk(value, f"{key}.")
            elif is_boxes(types[f.name]):
                if not value:
                    items[key] = ()
                for i, box in enumerate(value):
                    walk(box, f"{key}[{i}].")
            else:
                items[key] = value

    walk(config, "")
    return items


def setting_rule(key: str) -> tuple[Any, Rule | None]:
    """The type and :class:`Rule` of the setting at dotted ``key`` (vector items: the vector's).

    Raises
    ------
    ConfigError
        No such key.
    """
    cls: Any = Config
    hint: Any = Config
    rule: Rule | None = None
    for part in _parse_key(key):
        if isinstance(part, int):
            if hint == Vec3:
                hint = float
            elif is_boxes(hint):
                hint = cls = BoxConfig
            else:
                raise error(key, "no such key")
            continue
        if not (is_dataclass(cls) and part in hints(cls)):
            raise error(key, "no such key")
        hint = hints(cls)[part]
        rule = rule_of(cls, part)
        cls = hint
    return hint, rule
