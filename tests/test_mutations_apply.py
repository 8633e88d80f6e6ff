"""The mutation check's list stays true to the code: each mutation's text occurs exactly once
(bench/mutate_safety.py --check), so a refactor cannot silently retire a mutation."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_every_safety_mutation_applies_to_todays_code():
    done = subprocess.run(
        [sys.executable, "bench/mutate_safety.py", "--check"],
        check=False,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "mutations apply" in done.stdout
