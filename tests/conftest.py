"""Test-wide settings: hypothesis is derandomised under CI so a run there is repeatable.

Locally hypothesis explores new examples each run (and keeps failures in .hypothesis/);
with CI=true every run draws the same examples, so CI's verdict does not depend on luck.
"""

import os

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
settings.register_profile("dev", deadline=None)
settings.load_profile("ci" if os.environ.get("CI") else "dev")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Tests marked slow (real processes, timing) run one after another on one xdist worker
    (``--dist loadgroup``), beside the quick in-process tests on the other: two of them at once
    would time each other's processes on two cores."""
    for item in items:
        if item.get_closest_marker("slow") is not None:
            item.add_marker(pytest.mark.xdist_group("processes"))
