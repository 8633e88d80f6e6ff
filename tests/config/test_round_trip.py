"""dump_toml output loads back to an equal configuration; the documented example is the dump."""

import tomllib
from pathlib import Path

from hypothesis import example, given

from payload_ctrl.config import (
    Config,
    config_items,
    default_config,
    dump_toml,
    load_config_text,
)
from tests.config.strategies import RELAXED, configs

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "config.example.toml"


@RELAXED
@given(configs())
@example(default_config())
def test_dump_loads_back_equal(config: Config):
    text = dump_toml(config)
    assert load_config_text(text) == config
    assert load_config_text(dump_toml(config, comments=False)) == config


@RELAXED
@given(configs())
def test_dump_names_every_key_with_its_value(config: Config):
    """The dump is complete: every setting appears, so it stands alone without the defaults."""
    data = tomllib.loads(dump_toml(config, comments=False))
    for key, value in config_items(config).items():
        node: object = data
        for part in key.replace("]", "").replace("[", ".").split("."):
            node = node[int(part)] if isinstance(node, list) else node[part]  # type: ignore[index]
        assert node == (list(value) if isinstance(value, tuple) else value), key


def test_strings_that_need_escaping_survive():
    base = default_config()
    text = dump_toml(base).replace('"payload-ctrl.tlog"', '"C:\\\\logs\\\\\\"x\\".tlog"')
    cfg = load_config_text(text)
    assert cfg.log.tlog_path == 'C:\\logs\\"x".tlog'
    assert load_config_text(dump_toml(cfg)) == cfg


def test_comments_state_each_keys_meaning_and_range():
    text = dump_toml(default_config())
    assert (
        "# servo speed limit (rpm); an AX-12A turns 59 rpm unloaded at 12 V [1 <= value <= 59]\n"
        "max_rpm = 10.0" in text
    )
    assert '# log level [one of: "debug", "info", "warning", "error"]\nverbosity = "info"' in text


def test_documented_example_is_the_default_dump():
    """docs/config.example.toml is generated: python -m payload_ctrl.config_cli > that file."""
    assert EXAMPLE.read_text(encoding="utf-8") == dump_toml(default_config())
