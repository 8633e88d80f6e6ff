"""docs/configuration.md stays true: every setting's row and every parameter's row is in it."""

from dataclasses import fields
from pathlib import Path

import pytest

from payload_ctrl.app.wiring import acts_at_once
from payload_ctrl.config import BoxConfig, Config, Rule, default_config, setting_rule, toml_value
from payload_ctrl.config.params import param_defs
from payload_ctrl.config_cli import config_dump_main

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
        acts = "at once" if acts_at_once(d.key) else "next start"
        rows.append(
            f"| `{d.name}` | {TYPE_NAMES[d.param_type]} | {rule.describe()} | `{d.key}` | {acts} |"
        )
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


@pytest.mark.parametrize(
    ("text", "line"),
    [
        ("[arm.j2]\nmax_deg = 200.0\n", "error: arm.j2.max_deg: 200.0 is above the maximum 180"),
        (
            "[[region.allowed]]\nlo = [-1, -1, 0]\nhi = [1, 1, 0.1]\n",
            "error: region: leaves out the parking pose (0.0, 90.0, -90.0) deg: end-effector"
            " outside the allowed region",
        ),
        (
            "[arm\n",
            "error: payload-ctrl.toml: not valid TOML (Expected ']' at the end of a table"
            " declaration (at line 1, column 5))",
        ),
    ],
)
def test_documented_error_lines_are_what_the_program_prints(
    tmp_path, monkeypatch, capsys, text, line
):
    monkeypatch.chdir(tmp_path)
    Path("payload-ctrl.toml").write_text(text, encoding="utf-8")
    assert config_dump_main("payload-ctrl.toml") == 2
    assert capsys.readouterr().err == line + "\n"
    assert f"  {line}" in DOC.read_text(encoding="utf-8").splitlines()
