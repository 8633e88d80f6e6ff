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

# the suite tests the sources: a compiled copy a developer built for replays (make native) is
# used only where a test asks for it (tests/app/test_native.py)
os.environ["PAYLOAD_CTRL_NATIVE"] = "0"


TIMING_SENSITIVE = frozenset(
    {
        "tests/system/test_fault_matrix.py",
        "tests/system/test_faults.py",
        "tests/system/test_power_cycle.py",
        "tests/system/test_hostile_mavlink.py",
        "tests/system/test_capture.py",
        "tests/clients/test_mavsdk.py",
        "tests/system/test_replay_exact.py",
    }
)
"""Real-process tests whose timing has failed them under heavy load (several suites at once),
and the one that makes such a load (two busy loops): never two of them at once."""


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Under ``-n 3 --dist loadgroup`` (the Makefile's) tests marked slow (real processes) run
    one file after another per worker: each file is one group, the timing-sensitive files
    together one group. So at most three process tests share the two cores (they spend most of
    their time waiting on real time), never two timing-sensitive ones, and the in-process tests
    fill in wherever there is room."""
    for item in items:
        if item.get_closest_marker("slow") is None:
            continue
        path = item.nodeid.split("::", 1)[0]
        group = "timing" if path in TIMING_SENSITIVE else path
        item.add_marker(pytest.mark.xdist_group(group))
