"""A partial file overrides only what it names; the rest keeps the defaults."""

import pytest

from payload_ctrl.config import (
    config_items,
    config_value,
    config_with,
    default_config,
    load_config_text,
)

DEFAULTS = config_items(default_config())


def changed_keys(text: str) -> dict[str, object]:
    items = config_items(load_config_text(text))
    keys = set(items) | set(DEFAULTS)
    return {k: items.get(k) for k in keys if items.get(k) != DEFAULTS.get(k)}


def test_empty_file_is_the_defaults():
    assert load_config_text("") == default_config()


def test_one_key_changes_one_setting():
    assert changed_keys("[arm.j2]\nmax_deg = 90.0") == {"arm.j2.max_deg": 90.0}


def test_keys_in_several_sections_change_only_those():
    text = '[mavlink]\ncompid = 42\nurl = "tcp:127.0.0.1:5760"\n[control]\ntilt_limit_deg = 20\n'
    assert changed_keys(text) == {
        "mavlink.compid": 42,
        "mavlink.url": "tcp:127.0.0.1:5760",
        "control.tilt_limit_deg": 20.0,
    }


def test_an_integer_for_a_float_setting_becomes_a_float():
    cfg = load_config_text("[control]\nhold_rate_hz = 25")
    assert isinstance(cfg.control.hold_rate_hz, float) and cfg.control.hold_rate_hz == 25.0


def test_a_box_list_in_the_file_replaces_the_default_list():
    text = (
        '[[region.allowed]]\nname = "front"\nlo = [0.0, -0.2, 0.0]\nhi = [0.3, 0.2, 0.3]\n'
        '[[region.keep_out]]\nname = "leg"\nlo = [-0.2, 0.1, 0.25]\nhi = [-0.1, 0.2, 0.35]\n'
    )
    cfg = load_config_text(text)
    assert [b.name for b in cfg.region.allowed] == ["front"]
    assert [b.name for b in cfg.region.keep_out] == ["leg"]
    assert cfg.region.allowed[0].hi == (0.3, 0.2, 0.3)
    assert cfg.arm == default_config().arm


def test_a_box_without_a_name_gets_an_empty_name():
    cfg = load_config_text("[[region.allowed]]\nlo = [-1, -1, -1]\nhi = [1, 1, 1]")
    assert cfg.region.allowed[0].name == ""


def test_inline_tables_and_dotted_keys_are_the_same_settings():
    a = load_config_text("arm.j1.max_deg = 120.0\n[mount]\nrpy_deg = [0, 0, 90]")
    b = load_config_text("[arm]\nj1 = { max_deg = 120.0 }\n[mount]\nrpy_deg = [0.0, 0.0, 90.0]")
    assert a == b
    assert a.arm.j1.max_deg == 120.0 and a.arm.j1.min_deg == -180.0


@pytest.mark.parametrize(
    ("key", "value"),
    [("arm.j1.max_deg", 120.0), ("region.allowed[0].hi[2]", 0.3), ("mount.rpy_deg[2]", 45.0)],
)
def test_config_with_changes_exactly_one_setting(key, value):
    cfg = config_with(default_config(), key, value)
    assert config_value(cfg, key) == value
    before, after = config_items(default_config()), config_items(cfg)
    diff = {k for k in before if before[k] != after[k]}
    assert len(diff) == 1 and key.startswith(diff.pop())
