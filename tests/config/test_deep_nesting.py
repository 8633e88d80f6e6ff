"""Deeply nested TOML is one clear refusal, not a RecursionError (found by the fuzzer)."""

import pytest

from payload_ctrl.config import load_config, load_config_text
from payload_ctrl.errors import ConfigError


@pytest.mark.parametrize(
    "text",
    ["[region]\nkeep_out = " + "[ " * 5000, "x = " + "{y = " * 5000, "a = " + "[" * 100_000],
    ids=["arrays", "inline tables", "a long run of brackets"],
)
def test_deeply_nested_toml_is_refused_with_the_source_name(text, tmp_path):
    with pytest.raises(ConfigError, match=r"^deep.toml: not valid TOML \(nested too deeply\)"):
        load_config_text(text, "deep.toml")
    path = tmp_path / "deep.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=f"^{path}: not valid TOML"):
        load_config(path)
