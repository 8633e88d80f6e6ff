"""A seeded mutator of valid inputs: the same seed gives the same inputs, run after run.

Each input is a valid seed (a frame, a datagram, a file) changed by one to four mutations: bit
flips, byte overwrites, truncation, deletion, insertion of random bytes, a splice of two seeds, a
slice repeated many times, interesting bytes (0x00, 0xFF, a start byte, a size edge), or plain
random bytes. A target may then fix the checksums up (``fixup``), so that wrong *content* behind
a right checksum reaches the checks after it.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Sequence

INTERESTING = (0x00, 0x01, 0x7F, 0x80, 0xFF, 0x62, 0xFD, 0xFE, 0x40, 0x41, 0x3F)
"""Bytes that sit on an edge of the parsers under test: start bytes, size bounds, signs."""


class Mutator:
    """Seeded inputs made from ``seeds``.

    Parameters
    ----------
    seeds:
        Valid inputs to start from.
    seed:
        The random generator's seed.
    fixup:
        Optional ``fixup(data, rng) -> data`` that recomputes checksums (applied to half).
    tokens:
        Byte strings worth inserting (e.g. TOML brackets and keys).
    max_len:
        Inputs are cut to this many bytes (bounded runs: a slice repeated 1000 times stays short).
    """

    def __init__(
        self,
        seeds: Sequence[bytes],
        seed: int,
        fixup: Callable[[bytes, random.Random], bytes] | None = None,
        tokens: Sequence[bytes] = (),
        max_len: int = 4096,
    ) -> None:
        if not seeds:
            raise ValueError("a mutator needs at least one seed")
        self.seeds = list(seeds)
        self.rng = random.Random(seed)
        self.fixup = fixup
        self.tokens = list(tokens)
        self.max_len = max_len
        self._ops: list[Callable[[bytearray], None]] = [
            self._flip_bit,
            self._flip_bit,
            self._set_byte,
            self._interesting,
            self._truncate,
            self._delete,
            self._insert,
            self._splice,
            self._repeat,
        ]
        if self.tokens:
            self._ops += [self._token, self._token]

    def next(self) -> bytes:
        """The next input."""
        rng = self.rng
        if rng.random() < 0.03:
            return rng.randbytes(rng.randrange(0, 80))
        data = bytearray(rng.choice(self.seeds))
        for _ in range(rng.choice((1, 1, 1, 2, 2, 3, 4))):
            rng.choice(self._ops)(data)
        out = bytes(data[: self.max_len])
        if self.fixup is not None and rng.random() < 0.5:
            out = self.fixup(out, rng)
        return out

    # ---------------------------------------------------------------- the mutations

    def _pos(self, data: bytearray) -> int:
        return self.rng.randrange(len(data)) if data else 0

    def _flip_bit(self, data: bytearray) -> None:
        if data:
            data[self._pos(data)] ^= 1 << self.rng.randrange(8)

    def _set_byte(self, data: bytearray) -> None:
        if data:
            data[self._pos(data)] = self.rng.randrange(256)

    def _interesting(self, data: bytearray) -> None:
        if data:
            data[self._pos(data)] = self.rng.choice(INTERESTING)

    def _truncate(self, data: bytearray) -> None:
        del data[self.rng.randrange(len(data) + 1) :]

    def _delete(self, data: bytearray) -> None:
        if data:
            at = self._pos(data)
            del data[at : at + self.rng.randrange(1, 9)]

    def _insert(self, data: bytearray) -> None:
        at = self.rng.randrange(len(data) + 1)
        data[at:at] = self.rng.randbytes(self.rng.randrange(1, 9))

    def _splice(self, data: bytearray) -> None:
        other = self.rng.choice(self.seeds)
        at = self.rng.randrange(len(data) + 1)
        cut = self.rng.randrange(len(other) + 1)
        if self.rng.random() < 0.5:
            data[at:] = other[cut:]  # this one's head, the other's tail
        else:
            data[at:at] = other  # a whole other seed inside this one

    def _repeat(self, data: bytearray) -> None:
        if data:
            at = self._pos(data)
            piece = data[at : at + self.rng.randrange(1, 5)]
            data[at:at] = piece * self.rng.choice((2, 10, 100, 1000))

    def _token(self, data: bytearray) -> None:
        at = self.rng.randrange(len(data) + 1)
        data[at:at] = self.rng.choice(self.tokens)
