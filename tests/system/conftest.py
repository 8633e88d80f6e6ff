"""Fixtures that start the whole system and always tear it down (SIGTERM, then SIGKILL)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.system.harness import CONFIG_TOML, RunningSystem, wait_for

MakeSystem = Callable[..., RunningSystem]


def start_ready(
    folder: Path,
    board_flags: tuple[str, ...] = (),
    kind: type[RunningSystem] = RunningSystem,
    config_toml: str = CONFIG_TOML,
    **flags: Any,
) -> RunningSystem:
    """Start the system (of ``kind``, with ``config_toml``; ``flags``: the vehicle's and the vision
    source's, see ``RunningSystem``) and wait until the arm is heard and reports PARKED."""
    system = kind(folder, board_flags, config_toml, **flags)
    try:
        system.start()
        gcs = system.gcs = system.station()
        wait_for("the arm's heartbeat", lambda: gcs.target, 30.0, lambda: gcs.pump(0.05))
        wait_for("the arm PARKED", lambda: gcs.arm_state == "PARKED", 30.0, lambda: gcs.pump(0.05))
        system.check_alive()
    except BaseException:
        print(system.diagnostics())
        system.close()
        raise
    return system


@pytest.fixture
def make_system(tmp_path: Path) -> Iterator[MakeSystem]:
    """``make_system(board_flags=(), config_toml=CONFIG_TOML)``: a running system, ended when the
    test ends."""
    systems: list[RunningSystem] = []

    def make(
        board_flags: tuple[str, ...] = (), config_toml: str = CONFIG_TOML, **flags: Any
    ) -> RunningSystem:
        system = start_ready(
            tmp_path / f"system{len(systems)}", board_flags, config_toml=config_toml, **flags
        )
        systems.append(system)
        return system

    yield make
    for system in systems:
        print(system.diagnostics())  # pytest shows it only when the test failed
        system.close()


@pytest.fixture(scope="module")
def shared_system(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RunningSystem]:
    """One running system for a module's independent checks."""
    system = start_ready(tmp_path_factory.mktemp("shared"))
    yield system
    print(system.diagnostics())
    system.close()
