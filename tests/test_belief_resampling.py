"""Resampling schemes: the copies property of systematic resampling, unbiasedness of all."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from blindsearch.belief.resampling import RESAMPLERS, get_resampler, residual, systematic


@settings(max_examples=60, deadline=None)
@given(n=st.integers(2, 300), seed=st.integers(0, 2**32 - 1),
       concentration=st.floats(0.05, 5.0))
def test_systematic_gives_floor_or_ceil_copies(n, seed, concentration):
    rng = np.random.default_rng(seed)
    w = rng.dirichlet(np.full(n, concentration))
    idx = systematic(w, rng)
    counts = np.bincount(idx, minlength=n)
    nw = n * w
    assert counts.sum() == n
    # Round-off of a cumulative sum can put a boundary a hair off: allow 1e-9 slack.
    assert np.all(counts >= np.floor(nw - 1e-9)) and np.all(counts <= np.ceil(nw + 1e-9))


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 200), seed=st.integers(0, 2**32 - 1))
def test_residual_keeps_the_deterministic_copies(n, seed):
    rng = np.random.default_rng(seed)
    w = rng.dirichlet(np.full(n, 0.3))
    counts = np.bincount(residual(w, rng), minlength=n)
    assert counts.sum() == n
    assert np.all(counts >= np.floor(n * w - 1e-9))


@pytest.mark.parametrize("name", sorted(RESAMPLERS))
def test_every_scheme_is_unbiased(name):
    """Mean copies over many draws = n w (filterpy's residual scheme fails this)."""
    rng = np.random.default_rng(7)
    n = 20
    w = rng.dirichlet(np.full(n, 0.5))
    fn = get_resampler(name)
    reps = 20000
    total = np.zeros(n)
    sq = np.zeros(n)
    for _ in range(reps):
        c = np.bincount(fn(w, rng, n), minlength=n)
        total += c
        sq += c * c
    mean = total / reps
    var = sq / reps - mean ** 2
    se = np.sqrt(np.maximum(var, 1e-4) / reps)
    assert np.all(np.abs(mean - n * w) < 5 * se + 1e-9), (mean, n * w)


def test_custom_resampler_and_unknown_name():
    def first(weights, rng, n=None):
        return np.zeros(len(weights) if n is None else n, dtype=np.int64)

    assert get_resampler(first) is first
    with pytest.raises(ValueError):
        get_resampler("nope")
