"""Resampling schemes: weights (N,) -> ancestor indices (n,).

All are unbiased (the expected number of copies of particle i is ``n w_i``). Systematic
is the default: lowest variance in practice and O(N) with one uniform draw. The residual
scheme draws its remainder from ``n w_i - floor(n w_i)`` (filterpy 2.0 uses
``w_i - floor(n w_i)``, which is biased; see ``shared/reference/lessons.md``).
Everything is ``cumsum`` + ``searchsorted``: no Python loop over particles.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

Resampler = Callable[[np.ndarray, np.random.Generator, "int | None"], np.ndarray]


def _cdf(weights: np.ndarray) -> np.ndarray:
    cdf = np.cumsum(weights, dtype=float)
    cdf /= cdf[-1]
    cdf[-1] = 1.0  # guards against round-off leaving the last bin short
    return cdf


def _pick(cdf: np.ndarray, u: np.ndarray) -> np.ndarray:
    idx = np.searchsorted(cdf, u, side="right")
    return np.minimum(idx, cdf.size - 1)


def systematic(weights: np.ndarray, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """One uniform offset, n evenly spaced points: every particle gets floor(n w) or ceil(n w)."""
    w = np.asarray(weights, dtype=float)
    n = w.size if n is None else int(n)
    u = (rng.random() + np.arange(n)) / n
    return _pick(_cdf(w), u)


def stratified(weights: np.ndarray, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """One uniform draw in each of n equal strata."""
    w = np.asarray(weights, dtype=float)
    n = w.size if n is None else int(n)
    u = (rng.random(n) + np.arange(n)) / n
    return _pick(_cdf(w), u)


def multinomial(weights: np.ndarray, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """n independent draws (the highest-variance scheme; a reference)."""
    w = np.asarray(weights, dtype=float)
    n = w.size if n is None else int(n)
    return _pick(_cdf(w), np.sort(rng.random(n)))


def residual(weights: np.ndarray, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """floor(n w_i) deterministic copies, the remainder drawn from ``n w_i - floor(n w_i)``.

    The remainder is drawn systematically (residual-systematic), which keeps the scheme
    unbiased and cheap.
    """
    w = np.asarray(weights, dtype=float)
    w = w / w.sum()
    n = w.size if n is None else int(n)
    nw = n * w
    counts = np.floor(nw).astype(np.int64)
    idx = np.repeat(np.arange(w.size), counts)
    rest = n - idx.size
    if rest > 0:
        r = nw - counts
        extra = systematic(r, rng, rest)
        idx = np.concatenate([idx, extra])
    return idx


RESAMPLERS: dict[str, Resampler] = {
    "systematic": systematic,
    "stratified": stratified,
    "multinomial": multinomial,
    "residual": residual,
}


def get_resampler(name_or_fn: str | Resampler) -> Resampler:
    """A resampler by name (``systematic``, ``stratified``, ``multinomial``, ``residual``)
    or a callable ``(weights, rng, n) -> indices`` passed through."""
    if callable(name_or_fn):
        return name_or_fn
    try:
        return RESAMPLERS[name_or_fn]
    except KeyError:
        raise ValueError(f"unknown resampler {name_or_fn!r} (known: {', '.join(RESAMPLERS)})"
                         ) from None
