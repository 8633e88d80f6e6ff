"""The optional parts of the install: which modules each extra of pyproject.toml brings, and the
check a command makes before it starts when it needs one.

``payload-ctrl run`` needs none of them; a plot, the replay's review, teleop's terminal UI and the
emulator's binary mode do. A command whose extra is missing stops before anything starts with
one line naming the extra to install.
"""

from __future__ import annotations

import importlib.util

from payload_ctrl.errors import PayloadCtrlError

EXTRA_MODULES: dict[str, tuple[str, ...]] = {
    "plots": ("matplotlib",),
    "review": ("plotly", "filterpy", "tqdm"),
    "teleop": ("prompt_toolkit",),
    "sim": ("unicorn",),
}
"""Top-level modules of each extra's packages (tests/deploy/test_packaging.py checks them
against pyproject.toml)."""


class MissingExtraError(PayloadCtrlError):
    """A command needs an extra that is not installed; the message names it."""


def missing_modules(extra: str) -> list[str]:
    """The modules of ``extra`` this environment cannot import."""
    return [m for m in EXTRA_MODULES[extra] if importlib.util.find_spec(m) is None]


def require_extra(extra: str, what: str) -> None:
    """Raise :class:`MissingExtraError` when ``extra``'s modules are not all installed."""
    missing = missing_modules(extra)
    if missing:
        raise MissingExtraError(
            f"{what} needs the '{extra}' extra ({', '.join(missing)} not installed): "
            f"pip install 'payload-ctrl[{extra}]'"
        )
