"""Line faults on the board's UART: bytes dropped or corrupted at a rate (seeded, reproducible).

Servo faults (silent, stalled, overloaded) live on ``Ax12``; a brown-out is ``BoardModel.brownout``;
a delay is the pacer's ``latency_s``; the device vanishing is the pty runner's.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field


@dataclass(slots=True)
class LineFaults:
    """Drop each byte with ``drop_rate`` and corrupt (flip 1-8 bits of) each with ``corrupt_rate``.

    ``dropped`` and ``corrupted`` count what was done.
    """

    drop_rate: float = 0.0
    corrupt_rate: float = 0.0
    seed: int = 0
    dropped: int = 0
    corrupted: int = 0
    _rng: random.Random = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("drop_rate", "corrupt_rate"):
            rate = getattr(self, name)
            if not 0.0 <= rate <= 1.0:
                raise ValueError(f"{name} = {rate}: need 0..1")
        self._rng = random.Random(self.seed)

    @property
    def active(self) -> bool:
        return self.drop_rate > 0.0 or self.corrupt_rate > 0.0

    def apply(self, data: bytes) -> bytes:
        """The bytes as they leave the faulty line."""
        if not self.active:
            return data
        rnd = self._rng.random
        out = bytearray()
        for b in data:
            if rnd() < self.drop_rate:
                self.dropped += 1
                continue
            if rnd() < self.corrupt_rate:
                self.corrupted += 1
                b ^= self._rng.randrange(1, 256)
            out.append(b)
        return bytes(out)
