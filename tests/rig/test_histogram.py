"""The real-time health's lag histogram: a fixed size however many samples, percentiles
never below the true value and at most one bin (1.8 %) above it, the maximum exact."""

from __future__ import annotations

import numpy as np
import pytest

from rig.plant.histogram import LOW_S, DurationHistogram


def test_percentiles_bracket_the_exact_ones_within_a_bin() -> None:
    rng = np.random.default_rng(1)
    samples = np.concatenate([np.zeros(500), rng.lognormal(np.log(2e-4), 1.0, 20_000)])
    h = DurationHistogram()
    for x in samples:
        h.add(float(x))
    assert h.count == len(samples)
    assert h.max_s == pytest.approx(samples.max())
    assert h.sum_s == pytest.approx(samples.sum())
    for q in (50, 90, 99, 99.9):
        exact = float(np.percentile(samples, q, method="inverted_cdf"))
        got = h.percentile_s(q)
        assert exact <= got <= max(exact * 10 ** (1 / 128), LOW_S) * (1 + 1e-12), q


def test_the_histogram_does_not_grow_with_the_samples() -> None:
    h = DurationHistogram()
    size = h.counts.nbytes
    for x in np.linspace(0.0, 200.0, 50_000):
        h.add(float(x))
    assert h.counts.nbytes == size
    assert h.percentile_s(100) == 200.0  # above the top bin: the exact maximum
    assert DurationHistogram().percentile_s(99) == 0.0


def test_a_plant_never_behind_reads_zero_lag() -> None:
    h = DurationHistogram()
    for _ in range(1000):
        h.add(0.0)
    assert h.percentile_s(99) == 0.0
    assert h.max_s == 0.0
