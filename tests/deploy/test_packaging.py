"""The install of pyproject.toml: every package of the tree ships, the extras' modules are the
ones the code checks for, and ``payload-ctrl run`` imports nothing beyond its own dependencies."""

from __future__ import annotations

import importlib.metadata
import importlib.util
import re
import sys
import tomllib
from pathlib import Path

import pytest

from mcu_emulator import native
from payload_ctrl.extras import EXTRA_MODULES, MissingExtraError, require_extra
from sitl_scripts.ground_station import capture
from tests.system.conftest import start_ready
from tests.system.harness import RunningSystem

ROOT = Path(__file__).resolve().parents[2]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
SETUPTOOLS = PYPROJECT["tool"]["setuptools"]
OWN = ("payload_ctrl", "mcu_emulator", "mavlink_defs", "sitl_scripts", "payload")
STARTUP = ("_distutils_hack", "__editable__", "sitecustomize")
"""Imported by the interpreter's start (site, .pth files) before any code of ours runs."""


def requirement_name(text: str) -> str:
    """The normalised distribution name of a requirement string."""
    match = re.match(r"[A-Za-z0-9._-]+", text)
    assert match is not None, text
    return re.sub(r"[-_.]+", "-", match.group(0)).lower()


def extra_requirements(extra: str) -> set[str]:
    """The distributions an extra brings, its references to other extras followed."""
    names = set()
    for req in PYPROJECT["project"]["optional-dependencies"][extra]:
        own = re.fullmatch(r"payload-ctrl\[([a-z,]+)\]", req)
        if own:
            for other in own.group(1).split(","):
                names |= extra_requirements(other)
        else:
            names.add(requirement_name(req))
    return names


def test_every_package_of_the_tree_ships_and_the_firmware_core_with_them() -> None:
    tree = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for top in OWN[:-1]
        for init in (ROOT / top).rglob("__init__.py")
    }
    listed = set(SETUPTOOLS["packages"])
    assert listed - tree == {"mcu_emulator.firmware_core"}
    assert tree <= listed
    core = ROOT / SETUPTOOLS["package-dir"]["mcu_emulator.firmware_core"]
    assert core == native.CORE_DIR
    shipped = SETUPTOOLS["package-data"]["mcu_emulator.firmware_core"]
    assert {p.name for p in core.iterdir()} == {p.name for g in shipped for p in core.glob(g)}
    assert all((core / s).is_file() for s in native.SOURCES)


def test_each_extras_modules_are_its_requirements_in_pyproject() -> None:
    for extra, modules in EXTRA_MODULES.items():
        assert {m.replace("_", "-") for m in modules} == extra_requirements(extra), extra
    suite = extra_requirements("test")
    assert all(extra_requirements(extra) <= suite for extra in EXTRA_MODULES)


def test_a_missing_extra_is_named_with_the_install_line(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(EXTRA_MODULES, "plots", ("matplotlib", "no_such_module_here"))
    with pytest.raises(MissingExtraError) as caught:
        require_extra("plots", "payload-ctrl workspace")
    assert str(caught.value) == (
        "payload-ctrl workspace needs the 'plots' extra (no_such_module_here not installed): "
        "pip install 'payload-ctrl[plots]'"
    )
    require_extra("teleop", "payload-ctrl teleop")  # installed here: nothing said


def runtime_modules() -> set[str]:
    """Top-level modules of the runtime dependencies (no extra), theirs included."""
    providers: dict[str, set[str]] = {}
    for module, dists in importlib.metadata.packages_distributions().items():
        for dist in dists:
            providers.setdefault(re.sub(r"[-_.]+", "-", dist).lower(), set()).add(module)
    wanted = [requirement_name(r) for r in PYPROJECT["project"]["dependencies"]]
    seen: set[str] = set()
    while wanted:
        name = wanted.pop()
        if name in seen:
            continue
        seen.add(name)
        for req in importlib.metadata.requires(name) or []:
            if "extra ==" not in req:
                wanted.append(requirement_name(req))
    return {m for name in seen for m in providers.get(name, set())}


class ImportTimedSystem(RunningSystem):
    """The system with the controller run under ``python -X importtime``."""

    def __init__(self, folder: Path, *args: object, **kwargs: object) -> None:
        super().__init__(folder, *args, **kwargs)  # type: ignore[arg-type]
        self.controller.args[1:1] = ["-X", "importtime"]


@pytest.mark.slow
def test_a_capture_cycle_of_run_imports_only_its_dependencies(tmp_path: Path) -> None:
    system = start_ready(tmp_path, kind=ImportTimedSystem)
    try:
        assert system.gcs is not None
        # the cycle takes `run` through its paths; whether it completes is test_capture's
        capture(system.gcs, (0.10, 0.0, 0.28))
    finally:
        system.close()
    tried = {  # -X importtime lists failed attempts too (copy's ``org.python.core``)
        line.rsplit("|", 1)[1].strip().split(".")[0]
        for line in system.controller.stderr().splitlines()
        if line.startswith("import time:") and not line.endswith("imported package")
    }
    imported = {m for m in tried if importlib.util.find_spec(m) is not None}
    assert "pymavlink" in imported  # the log is the run's
    allowed = set(sys.stdlib_module_names) | set(OWN) | runtime_modules()
    foreign = {m for m in imported - allowed if not m.startswith(STARTUP)}
    assert foreign == set(), "imported by `payload-ctrl run`, from no runtime dependency"
