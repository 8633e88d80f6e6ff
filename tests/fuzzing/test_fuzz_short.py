"""A short seeded fuzz run of every parser of outside bytes (``make fuzz`` runs a million each)."""

import pytest

from tests.fuzzing.mutator import Mutator
from tests.fuzzing.targets import all_targets, run

INPUTS = 3000
SEED = 20261215


@pytest.mark.parametrize("index", range(len(all_targets())), ids=[t.name for t in all_targets()])
def test_a_short_fuzz_run_has_no_escape_and_breaks_no_property(index):
    target = all_targets()[index]
    tally = run(target, INPUTS, SEED + index)
    assert tally.first_failures == []
    assert (tally.escapes, tally.violations, tally.wrong_checksum_accepts) == (0, 0, 0)
    assert tally.inputs == INPUTS
    # the run reached both sides of the parser's checks
    assert tally.accepted > INPUTS // 50
    assert tally.refused > INPUTS // 10


def test_the_same_seed_gives_the_same_inputs():
    seeds = [b"b\x01\xa3\x06", b"hello world"]
    a = Mutator(seeds, 7)
    b = Mutator(seeds, 7)
    assert [a.next() for _ in range(200)] == [b.next() for _ in range(200)]
    assert len({Mutator(seeds, 8).next() for _ in range(50)} | {a.next()}) > 1
