"""The compiled copy for replays (payload_ctrl/tools/native.py): used only while it is the
sources' build, and it replays a flight to the very summary the sources give."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from payload_ctrl.tools import native
from sitl_scripts.sim_flight import record_flight


def test_without_a_copy_a_replay_runs_the_sources_and_says_nothing(tmp_path: Path):
    assert native.status(tmp_path) == "none"
    assert native.choose(tmp_path) == (False, "")


def test_a_copy_of_other_sources_is_not_used_and_the_replay_says_why(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    monkeypatch.delenv(native.ENV_SWITCH, raising=False)
    monkeypatch.delenv(native.ENV_CHILD, raising=False)
    sources = native.source_digest()
    sources["payload_ctrl/core/controller.py"] = "0" * 64  # edited since the build
    (tmp_path / native.MANIFEST).write_text(json.dumps(native.manifest(tmp_path, sources)))
    use, why = native.choose(tmp_path)
    assert not use
    assert "out of date: payload_ctrl/core/controller.py changed since the build" in why
    assert "make native" in why
    sources = native.source_digest()
    sources["python"] = ".cpython-39-x86_64-linux-gnu.so"
    (tmp_path / native.MANIFEST).write_text(json.dumps(native.manifest(tmp_path, sources)))
    assert native.choose(tmp_path) == (
        False,
        "the compiled copy is not used, built for another Python"
        " (.cpython-39-x86_64-linux-gnu.so): `make native` rebuilds it",
    )
    (tmp_path / native.MANIFEST).write_text(json.dumps(native.source_digest()))  # older build
    assert not native.choose(tmp_path)[0]
    (tmp_path / native.MANIFEST).write_text(json.dumps(native.manifest(tmp_path)))
    assert native.choose(tmp_path) == (True, "")  # the sources' build
    monkeypatch.setenv(native.ENV_SWITCH, "0")
    assert native.choose(tmp_path) == (False, "")  # switched off
    monkeypatch.setenv(native.ENV_SWITCH, "1")
    monkeypatch.setenv(native.ENV_CHILD, "1")
    assert native.choose(tmp_path) == (False, "")  # already in it


def _fake_copy(build_dir: Path) -> Path:
    """A copy as a build leaves it: a compiled module, a source copied beside it, the
    manifest."""
    core = build_dir / "payload_ctrl" / "core"
    core.mkdir(parents=True)
    (core / f"controller{native.source_digest()['python']}").write_bytes(b"\x7fELF compiled")
    source = native.ROOT / "payload_ctrl" / "core" / "scheduler.py"
    (core / "scheduler.py").write_bytes(source.read_bytes())
    (build_dir / native.MANIFEST).write_text(json.dumps(native.manifest(build_dir)))
    return core


def test_a_copy_changed_since_its_build_is_refused_and_says_what(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    """Before: the manifest named the sources only, so a tampered copy (a compiled module
    swapped, a sitecustomize.py planted beside it) still showed as fresh and ran."""
    monkeypatch.delenv(native.ENV_SWITCH, raising=False)
    monkeypatch.delenv(native.ENV_CHILD, raising=False)
    core = _fake_copy(tmp_path / "copy")
    assert native.choose(tmp_path / "copy") == (True, "")
    module = next(core.glob("controller*"))
    module.write_bytes(b"\x7fELF something else")
    use, why = native.choose(tmp_path / "copy")
    assert not use and f"{module.name} changed since the build" in why, why

    core = _fake_copy(tmp_path / "planted")
    (tmp_path / "planted" / "sitecustomize.py").write_text("print('hello')\n")
    assert "sitecustomize.py added since the build" in native.status(tmp_path / "planted")

    core = _fake_copy(tmp_path / "gone")
    (core / "scheduler.py").unlink()
    assert "scheduler.py gone since the build" in native.status(tmp_path / "gone")

    core = _fake_copy(tmp_path / "other")
    (core / "scheduler.py").write_text("# not the sources\n")
    built = native.manifest(tmp_path / "other")  # a manifest made to match the copy
    (tmp_path / "other" / native.MANIFEST).write_text(json.dumps(built))
    assert "not the sources' build" in native.status(tmp_path / "other")


def test_two_builds_at_once_compile_once_and_both_find_the_copy_fresh(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    """Before: two at once (a replay bench beside the suite) built into the same folder, and
    each took the other's half-made copy away ("No such file or directory: 'build'")."""
    monkeypatch.delenv(native.ENV_SWITCH, raising=False)
    compiled: list[Path] = []

    def slow_build(build_dir: Path) -> bool:
        compiled.append(build_dir)
        time.sleep(0.3)
        _fake_copy(build_dir)
        return True

    monkeypatch.setattr(native, "_build", slow_build)
    with ThreadPoolExecutor(2) as pool:
        done = list(pool.map(lambda _: native.build(tmp_path / "copy"), range(2)))
    assert done == [True, True]
    assert compiled == [tmp_path / "copy"]
    assert native.status(tmp_path / "copy") == "fresh"


def test_the_child_that_runs_the_copy_writes_no_bytecode_into_it():
    assert native.child_env()["PYTHONDONTWRITEBYTECODE"] == "1"


@pytest.mark.slow
def test_the_compiled_copy_replays_a_flight_to_the_summary_the_sources_give(tmp_path: Path):
    if native.status() != "fresh":
        assert native.build(), "mypyc could not build the copy"
    assert native.status() == "fresh"
    stem = record_flight(tmp_path / "flight", 45.0, move_period_s=20.0)

    def replay(switch: str, *flags: str) -> subprocess.CompletedProcess[str]:
        env = {k: v for k, v in os.environ.items() if k != native.ENV_CHILD}
        env[native.ENV_SWITCH] = switch
        return subprocess.run(
            [sys.executable, "-m", "payload_ctrl.cli", "replay", str(stem), "--json", *flags],
            env=env,
            capture_output=True,
            text=True,
            check=False,
            timeout=120,
        )

    for flags in ((), ("--emulate-board",)):  # the recorded board, and the emulated one
        compiled, pure = replay("1", *flags), replay("0", *flags)
        assert (compiled.returncode, pure.returncode) == (0, 0), compiled.stderr + pure.stderr
        summary = json.loads(compiled.stdout)
        assert summary == json.loads(pure.stdout)
        assert summary["same"] and summary["board_commands"]["reproduced"] >= 2
        assert summary["emulated_board"] is bool(flags)
        assert "the compiled copy" in compiled.stderr
        assert "compiled" not in pure.stderr
    assert native.status() == "fresh"  # the replays added nothing to it
    module = next((native.BUILD_DIR / "payload_ctrl" / "core").glob("controller.*.so"))
    original = module.read_bytes()
    try:
        module.write_bytes(original + b"\0")  # tampered
        assert "changed since the build" in native.status()
        tampered = replay("1")
        assert "the compiled copy is not used" in tampered.stderr
        assert json.loads(tampered.stdout) == json.loads(replay("0").stdout)
    finally:
        module.write_bytes(original)
    assert native.status() == "fresh"
