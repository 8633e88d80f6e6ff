"""Writing the configuration as TOML: every key, each with a comment of its meaning and range.

The dump reads back to an equal :class:`~payload_ctrl.config.Config`; its first and last lines
mark it, so a dump cut short is refused when read.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import fields

import tomlkit

from payload_ctrl.config.rules import Rule, hints, is_boxes, is_section, rule_of
from payload_ctrl.config.schema import BoxConfig, Config

DUMP_FIRST_LINE = (
    "# payload-ctrl configuration, as `config --dump` writes it; a line marks its end."
)
DUMP_LAST_LINE = "# end of the payload-ctrl configuration"
"""The first and last lines of a dump: a file that has the first and not the last is cut short."""
_HEADER = """\
Units are in the key names: _m metres, _deg degrees, _s seconds, _hz hertz, _rpm revolutions
a minute. A file may name only the keys it changes; the rest keep these defaults. A list of
boxes given in a file replaces the default list. See docs/configuration.md."""


def comment_lines(text: str) -> list[str]:
    """``text`` as ``# ...`` lines, one per line of text (blank lines become a bare ``#``)."""
    return [f"# {line}".rstrip() for line in text.splitlines()]


def dump_toml(config: Config, *, comments: bool = True) -> str:
    """``config`` as TOML that :func:`load_config_text` reads back to an equal Config.

    Every key is written; with ``comments`` each one has a comment with its meaning and range.
    """
    lines: list[str] = [DUMP_FIRST_LINE, *comment_lines(_HEADER)] if comments else []
    for f in fields(config):
        _emit_table(lines, f.name, getattr(config, f.name), comments)
    if comments:
        lines += ["", DUMP_LAST_LINE]
    return "\n".join(lines).lstrip("\n") + "\n"


def _doc_of(cls: type) -> str:
    return inspect.cleandoc(cls.__doc__ or "").split("\n\n")[0]


def _key_comment(rule: Rule | None) -> list[str]:
    if rule is None:
        return []
    text = rule.doc
    if rule.describe():
        text += f" [{rule.describe()}]"
    return comment_lines(text)


def _emit_table(lines: list[str], path: str, obj: object, comments: bool) -> None:
    cls = type(obj)
    lines.append("")
    if comments:
        lines.extend(comment_lines(_doc_of(cls)))
    lines.append(f"[{path}]")
    _emit_keys(lines, obj, comments)
    for f in fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        if is_section(hints(cls)[f.name]):
            _emit_table(lines, f"{path}.{f.name}", value, comments)
        elif is_boxes(hints(cls)[f.name]) and value:
            lines.append("")
            if comments:
                lines.extend(_key_comment(rule_of(cls, f.name)))
                lines.extend(_box_key_comments())
            for box in value:
                lines.append(f"[[{path}.{f.name}]]")
                _emit_keys(lines, box, False)


def _box_key_comments() -> list[str]:
    out = []
    for f in fields(BoxConfig):
        rule = rule_of(BoxConfig, f.name)
        assert rule is not None
        bounds = f" [{rule.describe()}]" if rule.describe() else ""
        out.append(f"#   {f.name}: {rule.doc}{bounds}")
    return out


def _emit_keys(lines: list[str], obj: object, comments: bool) -> None:
    """The plain keys of a table (values and vectors; an empty box list as ``[]``)."""
    cls = type(obj)
    for f in fields(obj):  # type: ignore[arg-type]
        hint = hints(cls)[f.name]
        value = getattr(obj, f.name)
        if is_section(hint) or (is_boxes(hint) and value):
            continue
        if comments:
            lines.extend(_key_comment(rule_of(cls, f.name)))
        lines.append(f"{tomlkit.key(f.name).as_string()} = {toml_value(value)}")


def toml_value(value: object) -> str:
    """One setting's value as TOML (tomlkit's rendering: floats in their shortest form)."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"{value!r} is not a finite number")
    return str(tomlkit.item(list(value) if isinstance(value, tuple) else value).as_string())
