"""`payload-ctrl config --dump`: the effective configuration, or one error line and status 2."""

import subprocess
import sys
from pathlib import Path

import pytest

from payload_ctrl.config import config_with, default_config, load_config_text
from payload_ctrl.config_cli import config_dump_main


def test_dump_without_a_file_prints_the_defaults(capsys):
    assert config_dump_main(None) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert load_config_text(out) == default_config()


def test_dump_of_a_partial_file_prints_the_effective_config(tmp_path, capsys):
    path = tmp_path / "payload-ctrl.toml"
    path.write_text("[mavlink]\ncompid = 77\n")
    assert config_dump_main(str(path)) == 0
    out, _ = capsys.readouterr()
    assert load_config_text(out) == config_with(default_config(), "mavlink.compid", 77)


def test_refused_file_prints_one_error_line_and_returns_2(tmp_path, capsys):
    path = tmp_path / "payload-ctrl.toml"
    path.write_text("[mavlink]\ncompid = 3\n")
    assert config_dump_main(str(path)) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err == "error: mavlink.compid: 3 is below the minimum 7\n"


def test_unreadable_toml_is_one_line_too(tmp_path, capsys):
    path = tmp_path / "broken.toml"
    path.write_text("[arm\nx = 1\n")
    assert config_dump_main(str(path)) == 2
    _, err = capsys.readouterr()
    assert err.startswith(f"error: {path}: not valid TOML (")
    assert err.count("\n") == 1


def test_module_runs_as_a_program(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[log]\nverbosity = 3\n")
    done = subprocess.run(
        [sys.executable, "-m", "payload_ctrl.config_cli", str(path)],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
    )
    assert done.returncode == 2
    assert done.stderr == "error: log.verbosity: expected a string, got an integer\n"


@pytest.mark.parametrize(
    ("text", "error"),
    [
        ('[mavlink]\nurl = "udpin:127.0.0.1:99999"\n',
         "error: mavlink.url: 'udpin:127.0.0.1:99999': port 99999 is outside 0..65535\n"),
        ('[board]\nurl = ""\n',
         "error: board.url: '' is empty or holds spaces or control characters\n"),
    ],
    ids=["mavlink url", "board url"],
)  # fmt: skip
def test_a_file_run_would_refuse_is_refused_by_the_dump_too(
    tmp_path, capsys, text: str, error: str
):
    """Before: printed, exit 0, while ``run`` refused the same file with exit 2."""
    path = tmp_path / "payload-ctrl.toml"
    path.write_text(text)
    assert config_dump_main(str(path)) == 2
    out, err = capsys.readouterr()
    assert (out, err) == ("", error)


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="no /dev/full here")
def test_an_output_that_cannot_be_written_is_one_line_and_exit_2():
    """Before: a traceback and exit 1 on a full disk (OSError from the write)."""
    with open("/dev/full", "w") as full:
        done = subprocess.run(
            [sys.executable, "-m", "payload_ctrl.cli", "config", "--dump"],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            check=False,
            timeout=60,
        )
    assert done.returncode == 2
    assert done.stderr == "error: standard output: No space left on device\n"
