"""Streaming quantiles and histograms in constant memory: a relative-accuracy sketch (DDSketch) of a campaign's metric.

A value ``x != 0`` falls in the bucket ``k = ceil(log|x| / log g)``, ``g = (1 + a) / (1 - a)``; each
bucket holds a count, and the value returned for it, ``2 g^k / (g + 1)``, is within the relative
accuracy ``a`` of every value in it (Masson, Rim and Lee, "DDSketch", VLDB 2019). The memory is
the number of buckets, which grows with the logarithm of the values' range, never with their
count; the counts do not depend on the order of the values, so the quantiles are deterministic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: Magnitudes below this count as zero (the sketch's buckets start here).
TINY = 1e-300


@dataclass
class QuantileSketch:
    """Quantiles of a stream of finite numbers, each within ``accuracy`` (relative) of the exact one.

    ``count``, ``min`` and ``max`` are exact; non-finite values are counted apart (``nonfinite``)
    and never enter the quantiles.
    """

    accuracy: float = 0.005
    count: int = 0
    nonfinite: int = 0
    zeros: int = 0
    min: float = math.inf
    max: float = -math.inf
    positive: dict[int, int] = field(default_factory=dict)
    negative: dict[int, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not 0.0 < self.accuracy < 1.0:
            raise ValueError(f"accuracy must be in (0, 1), got {self.accuracy!r}")
        self._log_g = math.log((1.0 + self.accuracy) / (1.0 - self.accuracy))

    def add(self, values: object) -> None:
        """Add one number or an array of them."""
        x = np.asarray(values, dtype=float).ravel()
        finite = np.isfinite(x)
        self.nonfinite += int(np.sum(~finite))
        x = x[finite]
        if not len(x):
            return
        self.count += len(x)
        self.min = min(self.min, float(np.min(x)))
        self.max = max(self.max, float(np.max(x)))
        small = np.abs(x) < TINY
        self.zeros += int(np.sum(small))
        for store, part in ((self.positive, x[(x > 0) & ~small]), (self.negative, -x[(x < 0) & ~small])):
            if len(part):
                keys, counts = np.unique(np.ceil(np.log(part) / self._log_g).astype(np.int64), return_counts=True)
                for k, c in zip(keys.tolist(), counts.tolist(), strict=True):
                    store[k] = store.get(k, 0) + c

    def _value(self, k: int) -> float:
        g = math.exp(self._log_g)
        return 2.0 * math.exp(k * self._log_g) / (g + 1.0)

    def _buckets(self) -> list[tuple[float, int]]:
        """(value, count) of every bucket, in increasing value."""
        out = [(-self._value(k), self.negative[k]) for k in sorted(self.negative, reverse=True)]
        if self.zeros:
            out.append((0.0, self.zeros))
        out += [(self._value(k), self.positive[k]) for k in sorted(self.positive)]
        return out

    def quantile(self, q: float) -> float | None:
        """The value of rank ``q (count - 1)``, ``q`` in [0, 1], within the accuracy (exact at 0 and 1; None: empty)."""
        if not 0.0 <= q <= 1.0:
            raise ValueError(f"q must be in [0, 1], got {q!r}")
        if self.count == 0:
            return None
        if q == 0.0:
            return self.min
        if q == 1.0:
            return self.max
        rank = q * (self.count - 1)
        seen = 0
        for value, c in self._buckets():
            seen += c
            if seen > rank:
                return min(max(value, self.min), self.max)
        return self.max

    def histogram(self, bins: int) -> tuple[np.ndarray, np.ndarray]:
        """Counts over ``bins`` equal bins from min to max (each bucket in the bin of its value), and the edges."""
        if self.count == 0:
            return np.zeros(bins, dtype=np.int64), np.linspace(0.0, 1.0, bins + 1)
        lo, hi = self.min, self.max
        if hi <= lo:
            hi = lo + max(abs(lo), 1.0) * 1e-9
        edges = np.linspace(lo, hi, bins + 1)
        counts = np.zeros(bins, dtype=np.int64)
        for value, c in self._buckets():
            i = int(np.clip(np.searchsorted(edges, min(max(value, lo), hi), side="right") - 1, 0, bins - 1))
            counts[i] += c
        return counts, edges

    @property
    def size(self) -> int:
        """The number of buckets held (the sketch's memory)."""
        return len(self.positive) + len(self.negative) + (1 if self.zeros else 0)
