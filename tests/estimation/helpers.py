"""Small helpers shared by the estimation tests."""

from __future__ import annotations

from typing import TypeVar

T = TypeVar("T")


def present(value: T | None) -> T:
    """The value, which the test expects to exist."""
    assert value is not None
    return value
