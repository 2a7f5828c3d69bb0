"""The belief GMM: modes by weighted mean-shift, weights and covariances by weighted EM.

method.md section 3 and the paper's section V-A: the particle belief is summarised as a
Gaussian mixture whose components sit on the modes of the particle density. Choices:

* seeds: ``n_seeds`` particles picked deterministically in proportion to their weight
  (systematic selection with offset 1/2, so no random stream is consumed), plus the
  previous step's modes (warm start: the belief moves little per step);
* a second mean-shift pass is seeded from the particles farther than
  ``far_factor * bandwidth`` from every mode when they carry more than ``far_weight`` of
  the mass, so that a long tail (e.g. along an edge) is not folded into the heaviest
  component;
* EM starts from the modes with isotropic covariances ``bandwidth^2 I`` and weights in
  proportion to the kernel density at each mode, runs ``n_em_iter`` iterations, and adds
  ``covariance_floor^2`` to every covariance's diagonal (a component cannot be tighter
  than the filter can resolve; it also bounds U below);
* at most ``max_modes`` modes (the densest) are kept;
* components lighter than ``min_weight`` are dropped; the result is sorted heaviest
  first, so ``means[0]`` is x̂.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist

from blindsearch.belief.em import weighted_em
from blindsearch.belief.meanshift import merge_points, weighted_mean_shift

DEFAULT_BANDWIDTH = 0.03
"""Mean-shift bandwidth (m): the Gaussian kernel's standard deviation. Modes closer than
half of it are one mode: 1.5 cm is below the table features' spacing that matters (the
goal block is 3 x 6 cm) and above the filter's resolution."""

DEFAULT_COVARIANCE_FLOOR = 0.002
"""Smallest standard deviation (m) of a belief component, added in quadrature."""


def weighted_seeds(weights: np.ndarray, n: int) -> np.ndarray:
    """Indices of ``n`` particles picked in proportion to weight, deterministically."""
    cdf = np.cumsum(weights)
    cdf /= cdf[-1]
    idx = np.searchsorted(cdf, (np.arange(n) + 0.5) / n, side="right")
    return np.unique(np.minimum(idx, len(weights) - 1))


def fit_belief_gmm(particles: np.ndarray, weights: np.ndarray,
                   bandwidth: float = DEFAULT_BANDWIDTH, *,
                   init_modes: np.ndarray | None = None, n_seeds: int = 32,
                   n_em_iter: int = 3, covariance_floor: float = DEFAULT_COVARIANCE_FLOOR,
                   far_factor: float = 3.0, far_weight: float = 0.02,
                   min_weight: float = 1e-3, max_iter: int = 6, max_modes: int = 40,
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit the belief GMM to weighted particles.

    Parameters
    ----------
    particles : (N, 3) array
    weights : (N,) array
        Non-negative (normalised internally).
    bandwidth : float
        Mean-shift bandwidth, metres (default 0.03).
    init_modes : (M, 3) array, optional
        Extra seeds, typically the previous step's means (warm start).
    n_seeds : int
        Seeds drawn from the particles in proportion to weight.
    n_em_iter : int
        EM iterations after mean-shift (default 3).
    covariance_floor : float
        Standard deviation (m) added in quadrature to every component (default 2 mm).
    far_factor, far_weight : float
        Second-pass trigger: mass farther than ``far_factor * bandwidth`` from every mode
        exceeding ``far_weight``.
    min_weight : float
        Components lighter than this are dropped.
    max_iter : int
        Mean-shift iteration cap.
    max_modes : int
        At most this many modes (the densest) start the EM (default 40). While the
        belief is still spread through the air its kernel density has a bump every few
        centimetres, all of them noise; keeping them all costs time and buys nothing.

    Returns
    -------
    weights : (K,) array, descending
    means : (K, 3) array
    covariances : (K, 3, 3) array
    """
    x = np.asarray(particles, dtype=float)
    w = np.asarray(weights, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or len(w) != len(x):
        raise ValueError("particles must be (N, 3) and weights (N,)")
    keep = w > 1e-9 * w.max()
    x, w = x[keep], w[keep] / w[keep].sum()
    seeds = x[weighted_seeds(w, n_seeds)]
    if init_modes is not None and len(init_modes):
        seeds = np.concatenate([np.asarray(init_modes, dtype=float).reshape(-1, 3), seeds])
    modes, dens = weighted_mean_shift(x, w, seeds, bandwidth, max_iter=max_iter)
    d2 = cdist(x, modes, "sqeuclidean").min(axis=1)
    far = d2 > (far_factor * bandwidth) ** 2
    if w[far].sum() > far_weight:
        wf = w * far
        extra = x[weighted_seeds(wf, max(n_seeds // 2, 1))]
        m2, d2_ = weighted_mean_shift(x, w, extra, bandwidth, max_iter=max_iter)
        modes = np.concatenate([modes, m2])
        dens = np.concatenate([dens, d2_])
        sel = merge_points(modes, dens, 0.5 * bandwidth)
        modes, dens = modes[sel], dens[sel]
    if len(modes) > max_modes:  # modes come densest first from each pass
        top = np.argsort(-dens, kind="stable")[:max_modes]
        modes, dens = modes[top], dens[top]
    k = len(modes)
    pi0 = dens / dens.sum()
    cov0 = np.broadcast_to(bandwidth ** 2 * np.eye(3), (k, 3, 3)).copy()
    pi, mu, cov, _ = weighted_em(x, w, pi0, modes, cov0, n_iter=n_em_iter,
                                 reg_covar=covariance_floor ** 2, min_weight=min_weight)
    order = np.argsort(-pi, kind="stable")
    return pi[order], mu[order], cov[order]
