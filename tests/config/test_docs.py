"""docs/configuration.md stays true: every setting's row and every parameter's row is in it."""

from dataclasses import fields
from pathlib import Path

import pytest

from payload_ctrl.config import BoxConfig, Config, Rule, default_config, setting_rule
from payload_ctrl.params import param_defs
from payload_ctrl.toml_writer import toml_value

DOC = Path(__file__).resolve().parents[2] / "docs" / "configuration.md"
TYPE_NAMES = {1: "UINT8", 6: "INT32", 9: "REAL32"}
VEC3 = tuple[float, float, float]


def setting_rows() -> list[str]:
    """One markdown row per setting: key, default, accepted values, meaning."""
    rows = []

    def walk(node: object, prefix: str) -> None:
        for f in fields(node):  # type: ignore[arg-type]
            key = f"{prefix}{f.name}"
            hint, rule = setting_rule(key)
            value = getattr(node, f.name)
            if rule is None:  # a nested section
                walk(value, f"{key}.")
                continue
            if hint == VEC3:
                rows.append(
                    f"| `{key}` | `{toml_value(value)}` | each {rule.describe()} | {rule.doc} |"
                )
            elif isinstance(value, tuple):  # a list of boxes
                rows.append(f"| `{key}` | see below | | {rule.doc} |")
            else:
                rows.append(f"| `{key}` | `{toml_value(value)}` | {rule.describe()} | {rule.doc} |")

    walk(default_config(), "")
    for f in fields(BoxConfig):
        _, rule = setting_rule(f"region.allowed[0].{f.name}")
        assert rule is not None
        accepted = f"each {rule.describe()}" if rule.describe() else ""
        rows.append(f"| `{f.name}` | {accepted} | {rule.doc} |")
    return rows


def param_rows() -> list[str]:
    rows = []
    for d in param_defs():
        _, rule = setting_rule(d.key)
        assert isinstance(rule, Rule)
        rows.append(f"| `{d.name}` | {TYPE_NAMES[d.param_type]} | {rule.describe()} | `{d.key}` |")
    return rows


@pytest.mark.parametrize("row", setting_rows())
def test_every_setting_is_documented(row):
    assert row in DOC.read_text(encoding="utf-8").splitlines()


@pytest.mark.parametrize("row", param_rows())
def test_every_parameter_is_documented(row):
    assert row in DOC.read_text(encoding="utf-8").splitlines()


def test_every_section_has_a_heading():
    text = DOC.read_text(encoding="utf-8")
    for f in fields(Config):
        assert f"### `[{f.name}]`" in text
