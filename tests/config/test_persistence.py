"""Saving a parameter change into the user's file: only the value changes, the rest stays as
written; the previous file is kept; the replacement is atomic; a reload gives the same config."""

import os
import stat
from pathlib import Path

import pytest
from hypothesis import given

from payload_ctrl.atomic_file import write_text_atomic
from payload_ctrl.config import Config, config_with, default_config, load_config
from payload_ctrl.config.edit import backup_path, update_config_file
from payload_ctrl.errors import ConfigError
from tests.config.strategies import RELAXED, configs

USERS_FILE = """\
# my drone: Hexa 2, arm serial 0042
[arm.j1]
zero_tick = 500.0   # measured 2026-11-02 with the jig

  [arm.j2]
  max_deg = 95.0

[mount]
offset_m = [ 0.01,  0.0,  0.05 ]   # under the battery tray

[control]
tilt_limit_deg = 25
"""


def users_file(folder: Path, text: str = USERS_FILE) -> tuple[Path, Config]:
    """The user's file written in ``folder``, and the configuration it holds."""
    path = folder / "payload-ctrl.toml"
    path.write_text(text, encoding="utf-8")
    return path, load_config(path)


@RELAXED
@given(configs())
def test_any_config_saved_into_a_file_reloads_equal(tmp_path_factory, config):
    path = tmp_path_factory.mktemp("cfg") / "payload-ctrl.toml"
    path.write_text("# mine\n", encoding="utf-8")
    update_config_file(path, default_config(), config)
    assert load_config(path) == config
    assert path.read_text(encoding="utf-8").startswith("# mine\n")


def test_a_change_rewrites_only_its_value(tmp_path: Path):
    path, old = users_file(tmp_path)
    new = config_with(old, "arm.j1.zero_tick", 612.0)
    update_config_file(path, old, new)
    assert path.read_text(encoding="utf-8") == USERS_FILE.replace("500.0", "612.0")
    assert load_config(path) == new


def test_a_vector_item_changes_in_place_and_new_keys_join_their_table(tmp_path: Path):
    path, old = users_file(tmp_path)
    new = config_with(old, "mount.offset_m[2]", 0.06)
    new = config_with(new, "control.hold_rate_hz", 25.0)
    new = config_with(new, "filter.gate_sigma", 4.0)
    update_config_file(path, old, new)
    text = path.read_text(encoding="utf-8")
    assert "offset_m = [ 0.01,  0.0,  0.06 ]   # under the battery tray" in text
    assert "tilt_limit_deg = 25\nhold_rate_hz = 25.0\n" in text
    assert text.startswith(USERS_FILE.split("[mount]", maxsplit=1)[0])  # the rest as written
    assert "[filter]\ngate_sigma = 4.0" in text
    assert load_config(path) == new


def test_a_box_of_a_list_the_file_does_not_name_writes_the_whole_list(tmp_path: Path):
    path, old = users_file(tmp_path, "# empty but mine\n[log]\ntlog_path = ''\n")
    new = config_with(old, "region.allowed[0].hi[0]", 0.15)
    update_config_file(path, old, new)
    assert "[[region.allowed]]" in path.read_text(encoding="utf-8")
    assert load_config(path) == new


def test_the_previous_file_is_kept_as_a_backup(tmp_path: Path):
    path, old = users_file(tmp_path)
    first = config_with(old, "arm.j1.zero_tick", 612.0)
    update_config_file(path, old, first)
    assert backup_path(path).read_text(encoding="utf-8") == USERS_FILE
    second = config_with(first, "arm.j1.zero_tick", 620.0)
    update_config_file(path, first, second)
    assert load_config(backup_path(path)) == first
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "payload-ctrl.toml",
        "payload-ctrl.toml.bak",
    ]


def test_a_file_edited_since_it_was_read_is_not_overwritten(tmp_path: Path):
    path, old = users_file(tmp_path)
    edited = USERS_FILE.replace("max_deg = 95.0", "max_deg = 90.0")
    path.write_text(edited, encoding="utf-8")  # by hand, while the process runs
    with pytest.raises(ConfigError, match="changed since it was read; not overwritten"):
        update_config_file(path, old, config_with(old, "arm.j1.zero_tick", 612.0))
    assert path.read_text(encoding="utf-8") == edited
    assert not backup_path(path).exists()


def test_an_update_keeps_the_files_permission_bits(tmp_path: Path):
    path = tmp_path / "payload-ctrl.toml"
    path.write_text(USERS_FILE, encoding="utf-8")
    os.chmod(path, 0o600)
    old = load_config(path)
    update_config_file(path, old, config_with(old, "mavlink.compid", 77))
    assert stat.S_IMODE(path.stat().st_mode) == 0o600


def test_a_new_file_holds_only_the_change_and_is_readable_by_all(tmp_path: Path):
    path = tmp_path / "new.toml"
    new = config_with(default_config(), "mavlink.compid", 77)
    update_config_file(path, default_config(), new)
    assert path.read_text(encoding="utf-8") == "[mavlink]\ncompid = 77\n"
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


def test_a_new_file_follows_the_umask_and_a_given_mode_is_exact(tmp_path: Path):
    """Before: a new file was 0o644 whatever the umask (a service with umask 077 wrote files
    all could read), and no caller could ask for 0o600."""
    old = os.umask(0o077)
    try:
        write_text_atomic(tmp_path / "new.toml", "x = 1\n")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "new.toml").stat().st_mode) == 0o600
    secret = tmp_path / "secret"
    secret.write_text("old")
    os.chmod(secret, 0o666)
    write_text_atomic(secret, "new", mode=0o600)
    assert stat.S_IMODE(secret.stat().st_mode) == 0o600
    assert secret.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new.toml", "secret"]


def test_failed_replace_keeps_the_target_and_removes_the_temporary(tmp_path: Path):
    target = tmp_path / "occupied"
    target.mkdir()
    (target / "inside").write_text("kept")
    with pytest.raises(OSError):
        write_text_atomic(target, "new text")
    assert (target / "inside").read_text() == "kept"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["occupied"]


def test_save_into_a_missing_directory_raises_and_creates_nothing(tmp_path: Path):
    new = config_with(default_config(), "mavlink.compid", 77)
    with pytest.raises(OSError):
        update_config_file(tmp_path / "absent" / "payload-ctrl.toml", default_config(), new)
    assert list(tmp_path.iterdir()) == []


def test_a_file_of_dotted_keys_is_edited_too(tmp_path: Path):
    text = "arm.j1.zero_tick = 500.0  # jig\nmount.offset_m = [0.0, 0.0, 0.01]\n"
    path, old = users_file(tmp_path, text)
    new = config_with(old, "arm.j2.max_deg", 96.0)
    update_config_file(path, old, new)
    assert path.read_text(encoding="utf-8") == (
        "arm.j1.zero_tick = 500.0  # jig\narm.j2.max_deg = 96.0\n"
        "mount.offset_m = [0.0, 0.0, 0.01]\n"
    )
    assert load_config(path) == new


def test_what_cannot_be_placed_is_refused_and_nothing_written(tmp_path: Path):
    text = "arm = { j1 = { zero_tick = 500.0 } }\n"
    path, old = users_file(tmp_path, text)
    with pytest.raises(ConfigError, match=r"cannot be edited in place .*; not overwritten$"):
        update_config_file(path, old, config_with(old, "arm.j2.max_deg", 96.0))
    assert path.read_text(encoding="utf-8") == text
    assert not backup_path(path).exists()
