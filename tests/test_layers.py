"""No import runs back up the layers.

Every module of the library and its outside programs is parsed (ast, every ``import`` and
``from ... import`` at any depth, lazy ones in functions included) and each import of the
project's own modules is checked against the layer order below: a module may import its own
layer and those under it, never one above. ``sitl_scripts`` are outside programs: they may use
the library, the library never imports them (the demo starts them as processes).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

LAYERS: list[tuple[str, tuple[str, ...]]] = [
    (
        "vocabulary",
        (
            "payload_ctrl",  # the package itself: its __init__
            "payload_ctrl.errors",
            "payload_ctrl.atomic_file",
            "payload_ctrl.vectors",
            "payload_ctrl.kinematics",
            "payload_ctrl.estimation.samples",
            "mavlink_defs",
        ),
    ),
    ("estimation", ("payload_ctrl.estimation",)),
    ("core", ("payload_ctrl.core",)),
    (
        "adapters",
        (
            "payload_ctrl.board",
            "payload_ctrl.mavlink",
            "payload_ctrl.config",
            "mcu_emulator",  # the emulated board, a stand-in for the board link's far end
        ),
    ),
    ("app", ("payload_ctrl.app", "payload_ctrl.ground")),
    ("tools", ("payload_ctrl.tools", "payload_ctrl.cli", "payload_ctrl.config_cli")),
    ("outside programs", ("sitl_scripts",)),
]
"""Bottom up; a module's layer is that of the longest prefix naming it."""

PACKAGES = ("payload_ctrl", "mavlink_defs", "mcu_emulator", "sitl_scripts")
SKIPPED = ("mavlink_defs/generated",)
"""Generated code (pymavlink's dialect)."""

KNOWN: dict[tuple[str, str], str] = {}
"""Imports up the layers that are known and still to be moved (each fails the test once it is
gone, so the list cannot go stale)."""


def layer_of(module: str) -> int:
    """The index in ``LAYERS`` of ``module``'s layer (the longest matching prefix)."""
    best, best_len = -1, -1
    for index, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best_len:
                best, best_len = index, len(prefix)
    if best < 0:
        raise AssertionError(f"{module} is in no layer: add it to LAYERS")
    return best


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path, root: Path = ROOT) -> set[str]:
    """The project's modules ``path`` imports (absolute names; relative imports resolved)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    here = module_name(path, root).split(".")
    if path.name != "__init__.py":
        here = here[:-1]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = here[: len(here) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            found.add(base)
    return {name for name in found if name.split(".")[0] in PACKAGES}


def upward_imports(root: Path = ROOT) -> dict[tuple[str, str], str]:
    """(importer, imported) -> "layer -> layer" of every import that runs up the layers."""
    upward: dict[tuple[str, str], str] = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")) if (root / package).is_dir() else ():
            if any(path.relative_to(root).as_posix().startswith(s) for s in SKIPPED):
                continue
            importer = module_name(path, root)
            low = layer_of(importer)
            for imported in imports_of(path, root):
                high = layer_of(imported)
                if high > low:
                    upward[(importer, imported)] = f"{LAYERS[low][0]} -> {LAYERS[high][0]}"
    return upward


def test_no_module_imports_from_a_layer_above_its_own() -> None:
    upward = upward_imports()
    new = {edge: how for edge, how in upward.items() if edge not in KNOWN}
    assert not new, "imports up the layers:\n" + "\n".join(
        f"  {a} imports {b} ({how})" for (a, b), how in sorted(new.items())
    )


def test_the_known_upward_imports_are_still_there() -> None:
    gone = set(KNOWN) - set(upward_imports())
    assert not gone, f"no longer imported up the layers: take them out of KNOWN: {sorted(gone)}"


def test_the_library_never_imports_the_outside_programs() -> None:
    outside = layer_of("sitl_scripts")
    assert outside == len(LAYERS) - 1
    assert all(layer_of(m) < outside for m in ("payload_ctrl.tools.demo", "payload_ctrl.cli"))


def test_an_import_up_the_layers_is_found(tmp_path: Path) -> None:
    """The checker itself: a lazy import of the core inside an estimator's function is one."""
    estimation = tmp_path / "payload_ctrl" / "estimation"
    estimation.mkdir(parents=True)
    (tmp_path / "payload_ctrl" / "__init__.py").write_text("")
    (estimation / "__init__.py").write_text("")
    (estimation / "bad.py").write_text(
        "def f():\n    from ..core.events import Tick\n    return Tick\n"
    )
    assert upward_imports(tmp_path) == {
        ("payload_ctrl.estimation.bad", "payload_ctrl.core.events"): "estimation -> core"
    }
