"""Network soak: two arms, an operator's teleop bound to arm A over a lossy radio, and a hostile
second ground station (tests/system/network.py), for ``--duration`` seconds (default 600).

Prints the verdict: misdirected commands, unrequested motions and magnet changes per arm, STOPs
never answered, jogs done, what the hostile station sent. Exit 1 when anything failed.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tests.system.network import soak


def main() -> int:
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__)
    parser.add_argument("--duration", type=float, default=600.0, help="seconds of play")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--drop", type=float, default=0.2, help="radio loss each way (0..1)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="soak-network-") as tmp:
        verdict = soak(Path(tmp), args.duration, args.seed, args.drop)
    print("\n".join(verdict.lines()))
    return 0 if verdict.ok else 1


if __name__ == "__main__":
    sys.exit(main())
