"""Test-wide settings: hypothesis is derandomised under CI so a run there is repeatable.

Locally hypothesis explores new examples each run (and keeps failures in .hypothesis/);
with CI=true every run draws the same examples, so CI's verdict does not depend on luck.
"""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
settings.register_profile("dev", deadline=None)
settings.load_profile("ci" if os.environ.get("CI") else "dev")
