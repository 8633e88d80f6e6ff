"""A compiled copy of the package for replays: the same sources, compiled with mypyc.

A replay runs every recorded message through the process, which pure CPython does at about 0.7x
the rate mavutil merely reads a .tlog (docs/replay.md). mypyc (part of mypy) compiles the
per-message modules (``MODULES``) to C from their type hints, unchanged. The build goes into a
folder of its own (``build/native`` beside the package: a copy of ``payload_ctrl`` with the
compiled modules next to their sources), never into the package: the live controller
(``payload-ctrl run``) and the tests import the sources as they are, and only ``payload-ctrl
replay`` uses the copy, in a child process with the copy first on its path. ``mavlink_defs`` and
``mcu_emulator`` are copied for the build only (the compiled modules are typed against them) and
come from the sources when the copy runs.

The copy is used only while it is the sources' build, as it was built: its manifest holds a
hash of every ``.py`` of the three packages, the Python it was built for, and a hash of every
file of the copy itself (its compiled modules and the sources copied beside them, each the
sources' own). Any difference (an edit of the sources since, another interpreter, a file of the
copy changed, added or gone) makes the replay run the sources, saying why; the child that runs
the copy writes no bytecode into it. ``PAYLOAD_CTRL_NATIVE=0`` keeps a replay on the sources.

Run: ``python -m payload_ctrl.tools.native [--status | --remove]`` (``make native``).
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("payload_ctrl", "mavlink_defs", "mcu_emulator")
"""What the build copies and the manifest hashes (the compiled modules import across them); the
copy keeps only the first."""
BUILD_DIR = ROOT / "build" / "native"
MANIFEST = "manifest.json"
"""In the copy: what it is a build of (``manifest``: the Python, the sources' hashes at the
build, and the hashes of the copy's own files)."""
MODULES = (
    "payload_ctrl/app/board_reads.py",
    "payload_ctrl/app/explain.py",
    "payload_ctrl/app/param_changes.py",
    "payload_ctrl/app/players.py",
    "payload_ctrl/app/ports.py",
    "payload_ctrl/app/process.py",
    "payload_ctrl/app/recording.py",
    "payload_ctrl/app/replay.py",
    "payload_ctrl/app/replay_checks.py",
    "payload_ctrl/app/replay_passes.py",
    "payload_ctrl/app/replay_result.py",
    "payload_ctrl/app/snapshot.py",
    "payload_ctrl/app/upkeep.py",
    "payload_ctrl/board/convert.py",
    "payload_ctrl/core/controller.py",
    "payload_ctrl/core/grab.py",
    "payload_ctrl/core/phases.py",
    "payload_ctrl/core/refusals.py",
    "payload_ctrl/core/requests.py",
    "payload_ctrl/core/scheduler.py",
    "payload_ctrl/core/session.py",
    "payload_ctrl/core/status.py",
    "payload_ctrl/core/tracking.py",
    "payload_ctrl/core/vehicle.py",
    "payload_ctrl/estimation/angles.py",
    "payload_ctrl/estimation/attitude.py",
    "payload_ctrl/estimation/clock.py",
    "payload_ctrl/estimation/consistency.py",
    "payload_ctrl/estimation/constant_rate.py",
    "payload_ctrl/estimation/facade.py",
    "payload_ctrl/estimation/gating.py",
    "payload_ctrl/estimation/imm.py",
    "payload_ctrl/estimation/target_track.py",
    "payload_ctrl/mavlink/command_table.py",
    "payload_ctrl/mavlink/component.py",
    "payload_ctrl/mavlink/component_config.py",
    "payload_ctrl/mavlink/due_time.py",
    "payload_ctrl/mavlink/lean.py",
    "payload_ctrl/mavlink/publisher.py",
    "payload_ctrl/mavlink/vehicle_link.py",
)
"""The compiled modules: the replay, the process's step and what it calls per message. A class
that code outside the set subclasses takes ``allow_interpreted_subclasses`` (``ReplayListener``)
or stays a Python class (``LogError``, on the package's exception base). Left pure:
``board/protocol.py``, ``board/reports.py``, ``board/framing.py`` (frozen dataclasses with a
class-level id) and ``mavlink/adapter.py`` (it subclasses pymavlink's MAVLink)."""
GROUP = "payload_ctrl._native"
ENV_SWITCH = "PAYLOAD_CTRL_NATIVE"
"""``0``: replays stay on the sources."""
ENV_CHILD = "PAYLOAD_CTRL_NATIVE_CHILD"
"""Set in the child that runs the copy (it must not start another)."""


def source_digest() -> dict[str, str]:
    """sha256 of every ``.py`` of the packages (paths from the checkout's root), and the
    interpreter's extension suffix (a build is for one Python)."""
    digest = {"python": str(sysconfig.get_config_var("EXT_SUFFIX"))}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            digest[path.relative_to(ROOT).as_posix()] = hashlib.sha256(
                path.read_bytes()
            ).hexdigest()
    return digest


def build_digest(build_dir: Path) -> dict[str, str]:
    """sha256 of every file of the copy in ``build_dir`` but its manifest (paths from the copy's
    root)."""
    return {
        path.relative_to(build_dir).as_posix(): hashlib.sha256(path.read_bytes()).hexdigest()
        for path in sorted(build_dir.rglob("*"))
        if path.is_file() and path.relative_to(build_dir).as_posix() != MANIFEST
    }


def manifest(build_dir: Path, sources: dict[str, str] | None = None) -> dict[str, object]:
    """What the copy in ``build_dir`` is: the Python, the sources it was built from
    (``sources``, default the sources now) and its own files' hashes."""
    digest = sources if sources is not None else source_digest()
    return {
        "python": digest["python"],
        "sources": {k: v for k, v in digest.items() if k != "python"},
        "build": build_digest(build_dir),
    }


def _listed(paths: list[str], what: str) -> str:
    more = f" and {len(paths) - 3} more" if len(paths) > 3 else ""
    return f"{', '.join(paths[:3])}{more} {what}"


def status(build_dir: Path = BUILD_DIR) -> str:
    """``fresh``, ``none`` or why the copy in ``build_dir`` is not the sources' build as it was
    built."""
    path = build_dir / MANIFEST
    if not path.is_file():
        return "none"
    try:
        built = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return "damaged manifest"
    sources = built.get("sources") if isinstance(built, dict) else None
    files = built.get("build") if isinstance(built, dict) else None
    if not isinstance(sources, dict) or not isinstance(files, dict):
        return "a manifest without the copy's own hashes (an older build)"
    now = source_digest()
    if built.get("python") != now["python"]:
        return f"built for another Python ({built.get('python')})"
    sources = {**sources, "python": built["python"]}
    changed = sorted(k for k in now.keys() | sources.keys() if sources.get(k) != now.get(k))
    if changed:
        return f"out of date: {_listed(changed, 'changed since the build')}"
    copied = sorted(k for k, v in files.items() if k.endswith(".py") and sources.get(k) != v)
    if copied:
        return f"not the sources' build: {_listed(copied, 'not the sources built')}"
    have = build_digest(build_dir)
    added = sorted(have.keys() - files.keys())
    gone = sorted(files.keys() - have.keys())
    altered = sorted(k for k in have.keys() & files.keys() if have[k] != files[k])
    for paths, what in ((altered, "changed"), (added, "added"), (gone, "gone")):
        if paths:
            return f"not as built: {_listed(paths, f'{what} since the build')}"
    return "fresh"


def remove(build_dir: Path = BUILD_DIR) -> None:
    """Remove the copy."""
    shutil.rmtree(build_dir, ignore_errors=True)


def build(build_dir: Path = BUILD_DIR) -> bool:
    """Copy the packages and compile ``MODULES`` (mypyc, in a child Python) in a folder beside
    ``build_dir``, then put it in its place; on any failure return False and leave no copy
    (replays then run the sources). One build at a time: a second waits for the first (a lock
    file beside the folder) and is done when that one left a fresh copy."""
    build_dir.parent.mkdir(parents=True, exist_ok=True)
    with open(build_dir.with_name(build_dir.name + ".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        return status(build_dir) == "fresh" or _build(build_dir)


def _build(build_dir: Path) -> bool:
    digest = source_digest()  # before copying: an edit made meanwhile makes the copy stale
    work = build_dir.with_name(build_dir.name + ".building")
    remove(work)
    for package in PACKAGES:
        shutil.copytree(
            ROOT / package,
            work / package,
            ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.pyc"),
        )
    shutil.copy2(ROOT / "pyproject.toml", work / "pyproject.toml")  # mypy's settings
    with tempfile.TemporaryDirectory(prefix="payload-ctrl-mypyc-") as tmp:
        script = (
            "from setuptools import setup\n"
            "from mypyc.build import mypycify\n"
            "setup(name='payload-ctrl-native',"
            f" script_args=['build_ext', '--inplace', '--build-temp', {tmp!r}],"
            f" ext_modules=mypycify({list(MODULES)!r}, group_name={GROUP!r},"
            f" target_dir={tmp!r}))\n"
        )
        done = subprocess.run(
            [sys.executable, "-c", script],
            cwd=work,
            capture_output=True,
            text=True,
            check=False,
        )
    if done.returncode != 0:
        remove(work)
        remove(build_dir)
        tail = "\n".join((done.stdout + done.stderr).strip().splitlines()[-15:])
        print(f"mypyc build failed; replays run the sources:\n{tail}", file=sys.stderr)
        return False
    for package in PACKAGES[1:]:  # not compiled: the sources' own, with their data files
        remove(work / package)
    for leftover in ("build", ".mypy_cache"):  # the compiler's, not the copy's
        remove(work / leftover)
    (work / "pyproject.toml").unlink(missing_ok=True)
    built = manifest(work, digest)
    (work / MANIFEST).write_text(json.dumps(built, indent=1), encoding="utf-8")
    remove(build_dir)
    work.rename(build_dir)
    return True


def choose(build_dir: Path = BUILD_DIR) -> tuple[bool, str]:
    """Whether a replay runs in the compiled copy (fresh, not switched off, not already in it),
    and what to tell the user when a copy is there but not used ("" when nothing to say)."""
    if os.environ.get(ENV_CHILD) or os.environ.get(ENV_SWITCH, "1") == "0":
        return False, ""
    state = status(build_dir)
    if state == "none":
        return False, ""
    if state != "fresh":
        return False, f"the compiled copy is not used, {state}: `make native` rebuilds it"
    return True, ""


def child_env(build_dir: Path = BUILD_DIR) -> dict[str, str]:
    """The environment of a child Python that runs the copy (with ``-P``: the working folder
    must not come first and shadow it with the sources)."""
    env = dict(os.environ)
    env[ENV_CHILD] = "1"
    env["PYTHONDONTWRITEBYTECODE"] = "1"  # nothing is added to the copy: it stays as built
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(build_dir), env.get("PYTHONPATH", "")) if p)
    return env


def run_native(argv: Sequence[str], build_dir: Path = BUILD_DIR) -> int:
    """``payload-ctrl ARGV`` in a child Python that runs the copy; its exit status (128 + the
    signal's number when a signal ended it)."""
    code = subprocess.run(
        [sys.executable, "-P", "-m", "payload_ctrl.cli", *argv],
        env=child_env(build_dir),
        check=False,
    ).returncode
    return 128 - code if code < 0 else code


def running_native() -> bool:
    """Whether this process runs the compiled copy (the core imported from an extension)."""
    from payload_ctrl.core import controller

    return not controller.__file__.endswith(".py")


def main(argv: Sequence[str] | None = None) -> int:
    from payload_ctrl.tools.args import Parser

    parser = Parser(prog="python -m payload_ctrl.tools.native")
    what = parser.add_mutually_exclusive_group()
    what.add_argument("--status", action="store_true", help="say whether the copy is fresh")
    what.add_argument("--remove", action="store_true", help="remove the copy")
    args = parser.parse_args(argv)
    if args.status:
        print(status())
        return 0
    if args.remove:
        remove()
        return 0
    if status() == "fresh":
        print("compiled copy is fresh")
        return 0
    try:
        import mypyc  # noqa: F401
    except ImportError:
        print("mypyc missing (it comes with mypy): replays run the sources")
        return 0
    print(f"compiling {len(MODULES)} modules with mypyc into {BUILD_DIR} ...", flush=True)
    if not build():
        return 1
    print("built: fresh")
    return 0


if __name__ == "__main__":
    sys.exit(main())
