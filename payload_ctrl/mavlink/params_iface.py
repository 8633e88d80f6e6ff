"""What the PARAM protocol needs from the parameter table (implemented by the configuration)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol


class ParamStore(Protocol):
    """A fixed, ordered table of named numeric parameters.

    Names are at most 16 characters (MAVLink ``param_id``); the order and the set never change
    while the process runs, so a parameter's index is stable.
    """

    def names(self) -> Sequence[str]:
        """All parameter names, in their fixed order (the PARAM_VALUE ``param_index`` order)."""
        ...

    def get(self, name: str) -> float:
        """Current value of ``name``; raises ``KeyError`` if there is no such parameter."""
        ...

    def param_type(self, name: str) -> int:
        """MAV_PARAM_TYPE of ``name`` (REAL32 = 9, INT32 = 6, UINT8 = 1 ...)."""
        ...

    def set(self, name: str, value: float) -> tuple[bool, float, str]:
        """Try to set ``name`` to ``value``.

        Returns
        -------
        tuple of (bool, float, str)
            Whether it was accepted, the value now in force (the kept one when refused), and the
            reason when refused (empty when accepted).
        """
        ...
