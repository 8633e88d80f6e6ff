"""The examples in the estimation docstrings run and say what they show."""

from __future__ import annotations

import doctest
from types import ModuleType

import pytest

from payload_ctrl.estimation import attitude, clock


@pytest.mark.parametrize("module", [attitude, clock])
def test_docstring_examples(module: ModuleType):
    result = doctest.testmod(module)
    assert result.attempted > 0
    assert result.failed == 0
