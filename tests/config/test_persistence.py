"""Saving the configuration: atomic replacement, and a reload from disk gives the same config."""

import os
import stat

import pytest
from hypothesis import given

from payload_ctrl.atomic_file import write_text_atomic
from payload_ctrl.config import config_with, default_config, load_config, save_config
from tests.config.strategies import RELAXED, configs


@RELAXED
@given(configs())
def test_saved_config_reloads_equal(tmp_path_factory, config):
    path = tmp_path_factory.mktemp("cfg") / "payload-ctrl.toml"
    save_config(config, path)
    assert load_config(path) == config


def test_save_replaces_the_old_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "payload-ctrl.toml"
    path.write_text("[arm.j2]\nmax_deg = 90.0\n")
    new = config_with(default_config(), "mavlink.compid", 77)
    save_config(new, path)
    assert load_config(path) == new
    assert sorted(p.name for p in tmp_path.iterdir()) == ["payload-ctrl.toml"]


def test_save_keeps_the_files_permission_bits(tmp_path):
    path = tmp_path / "payload-ctrl.toml"
    path.write_text("")
    os.chmod(path, 0o600)
    save_config(default_config(), path)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600


def test_a_new_file_is_readable_by_all(tmp_path):
    path = tmp_path / "new.toml"
    save_config(default_config(), path)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


def test_failed_replace_keeps_the_target_and_removes_the_temporary(tmp_path):
    target = tmp_path / "occupied"
    target.mkdir()
    (target / "inside").write_text("kept")
    with pytest.raises(OSError):
        write_text_atomic(target, "new text")
    assert (target / "inside").read_text() == "kept"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["occupied"]


def test_save_into_a_missing_directory_raises_and_creates_nothing(tmp_path):
    with pytest.raises(OSError):
        save_config(default_config(), tmp_path / "absent" / "payload-ctrl.toml")
    assert list(tmp_path.iterdir()) == []
