"""A fixed-size histogram of non-negative durations: the rig's real-time health keeps
one instead of every sample, so an hour's run holds the same few kilobytes as a
second's.

Bins are logarithmic from :data:`LOW_S` to :data:`HIGH_S`, :data:`PER_DECADE` a decade
(each bin 1.8 % wide in ratio), with one bin below (zero included: a plant that is never
behind the clock) and one above. A percentile is read as the upper edge of the bin it
falls in: never below the true value and at most one bin's ratio above it (or
:data:`LOW_S`, for the zero bin); the maximum, the count and the sum are kept exactly.
"""

from __future__ import annotations

import math

import numpy as np

LOW_S = 1e-6
HIGH_S = 100.0
PER_DECADE = 128
_DECADES = round(math.log10(HIGH_S / LOW_S))
_BINS = _DECADES * PER_DECADE


class DurationHistogram:
    """Counts of durations (s) in fixed bins, with the exact count, sum and maximum."""

    def __init__(self) -> None:
        # [0]: below LOW_S (zero too); [1 .. _BINS]: the decades; [_BINS + 1]: above HIGH_S
        self.counts = np.zeros(_BINS + 2, dtype=np.int64)
        self.count = 0
        self.sum_s = 0.0
        self.max_s = 0.0

    def add(self, value_s: float) -> None:
        if value_s < LOW_S:
            index = 0
        elif value_s >= HIGH_S:
            index = _BINS + 1
        else:
            index = 1 + int(math.log10(value_s / LOW_S) * PER_DECADE)
        self.counts[index] += 1
        self.count += 1
        self.sum_s += value_s
        self.max_s = max(self.max_s, value_s)

    @staticmethod
    def upper_edge_s(index: int) -> float:
        """The upper edge of bin ``index`` (s)."""
        if index == 0:
            return LOW_S
        if index > _BINS:
            return math.inf
        return float(LOW_S * 10.0 ** (index / PER_DECADE))

    def percentile_s(self, q: float) -> float:
        """The ``q``-th percentile (0..100), as the upper edge of its bin, never above
        the maximum; 0 for an empty histogram."""
        if self.count == 0:
            return 0.0
        rank = max(1, math.ceil(q / 100.0 * self.count))
        index = int(np.searchsorted(np.cumsum(self.counts), rank))
        return min(self.upper_edge_s(index), self.max_s)
