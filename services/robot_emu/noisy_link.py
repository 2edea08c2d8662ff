"""A radio byte channel with impairments: bit flips, dropped bytes, truncated bursts.

Pure bytes in, bytes out, deterministic for a seed (the generator's state carries on
from call to call, so a run of calls is reproducible as a whole). Gaps between bit
flips and between drops are drawn geometrically, so a clean-ish link costs a few
random numbers per call rather than one per bit.
"""
from __future__ import annotations

import math
import random

BITS_PER_BYTE = 8


class NoisyLink:
    """bit_flip_rate per bit, drop_rate per byte, truncate_rate per apply() call."""

    def __init__(self, bit_flip_rate: float = 0.0, drop_rate: float = 0.0,
                 truncate_rate: float = 0.0, seed: int = 0) -> None:
        for name, rate in (("bit_flip_rate", bit_flip_rate), ("drop_rate", drop_rate),
                           ("truncate_rate", truncate_rate)):
            if not 0.0 <= rate <= 1.0:
                raise ValueError(f"NoisyLink: {name} must be in [0, 1], got {rate!r}")
        self.bit_flip_rate = bit_flip_rate
        self.drop_rate = drop_rate
        self.truncate_rate = truncate_rate
        self._rng = random.Random(seed)
        self._bits_to_next_flip = self._gap(bit_flip_rate)
        self._bytes_to_next_drop = self._gap(drop_rate)
        self.bits_flipped = 0
        self.bytes_dropped = 0
        self.truncations = 0

    def _gap(self, rate: float) -> float:
        """Trials before the next event of a Bernoulli(rate) process (geometric)."""
        if rate <= 0.0:
            return math.inf
        if rate >= 1.0:
            return 0
        return int(math.log(1.0 - self._rng.random()) / math.log(1.0 - rate))

    def apply(self, data: bytes) -> bytes:
        out = bytearray(data)
        n_bits = len(out) * BITS_PER_BYTE
        position = self._bits_to_next_flip
        while position < n_bits:
            out[position // BITS_PER_BYTE] ^= 1 << (position % BITS_PER_BYTE)
            self.bits_flipped += 1
            position += 1 + self._gap(self.bit_flip_rate)
        self._bits_to_next_flip = position - n_bits

        position = self._bytes_to_next_drop
        dropped = []
        while position < len(out):
            dropped.append(position)
            position += 1 + self._gap(self.drop_rate)
        self._bytes_to_next_drop = position - len(out)
        for index in reversed(dropped):
            del out[index]
        self.bytes_dropped += len(dropped)

        if out and self.truncate_rate > 0.0 and self._rng.random() < self.truncate_rate:
            out = out[:self._rng.randrange(len(out))]
            self.truncations += 1
        return bytes(out)
