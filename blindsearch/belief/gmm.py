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
* EM starts from the modes with weights in proportion to the kernel density at each mode;
  a mode near one of the previous step's components starts from that component's mean
  and covariance (warm start), a new one from itself with ``bandwidth^2 I``; it runs
  until converged (``em_tol``, at
  most ``n_em_iter`` iterations), and adds
  ``covariance_floor^2`` to every covariance's diagonal (a component cannot be tighter
  than the filter can resolve; it also bounds U below);
* at most ``max_modes`` modes (the densest) are kept;
* modes closer than ``merge_radius`` are one mode; the default, ``sqrt(7) * bandwidth``,
  is the radius of the flat kernel that smooths as much as our Gaussian one (per-axis
  variance r^2 / 7 in 3-D), which is also the radius within which scikit-learn's
  ``MeanShift`` suppresses near-duplicate centres. Along a stretch of edge the kernel
  density is a flat ridge on which mean-shift stops at every small bump; merged at half
  a bandwidth, those bumps became a chain of overlapping components whose entropy upper
  bound overstated U by up to a nat. (Two hypotheses closer than the radius become one
  component: at 3 cm that is 7.9 cm, more than the goal block's size.)
* **outliers**: particles farther than ``outlier_factor * bandwidth`` from every mode
  (a Gaussian kernel's weight there is below e^-8 of its peak) take no part in the EM of
  the mode components. They are grouped in cubes of side ``sqrt(7) * bandwidth`` and
  each cube becomes a component of its own (weighted mean and covariance, plus the
  floor), as scikit-learn's MeanShift leaves isolated points as clusters of their own. Folded into
  the nearest mode instead, the 0.1 % of mass that the uniform re-draws leave far from
  everything inflates that mode's covariance by an order of magnitude in volume and U by
  up to 2.4 nats (benchmarks/RESULTS.md);
* components lighter than ``min_weight`` are dropped from the mode components.

The result lists the mode components first, heaviest first, so ``means[0]`` is x̂, then
the outlier components, heaviest first (:class:`BeliefGMM` says how many are modes).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.distance import cdist

from blindsearch.belief.em import labelled_moments, weighted_em
from blindsearch.belief.meanshift import merge_points, weighted_mean_shift

DEFAULT_BANDWIDTH = 0.03
"""Mean-shift bandwidth (m): the Gaussian kernel's standard deviation; above the filter's
resolution, below the table's size. Modes closer than sqrt(7) of it (7.9 cm) are one."""

DEFAULT_COVARIANCE_FLOOR = 0.002
"""Smallest standard deviation (m) of a belief component, added in quadrature."""

FLAT_RADIUS = float(np.sqrt(7.0))
"""The radius (in bandwidths) of the flat kernel with our Gaussian kernel's smoothing: the
default merge radius and the side of the outlier cubes."""

DEFAULT_OUTLIER_FACTOR = 4.0
"""Particles farther than this many bandwidths from every mode are outliers."""


@dataclass(frozen=True)
class BeliefGMM:
    """A fitted belief GMM: mode components first (heaviest first), then outliers.

    Attributes
    ----------
    weights : (K,) array
        Sum to one over all K components.
    means : (K, 3) array
    covariances : (K, 3, 3) array
    n_modes : int
        The first ``n_modes`` components sit on modes of the particle density; the rest
        hold the outlying particles.
    """

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    n_modes: int

    def modes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The mode components only, weights renormalised."""
        k = self.n_modes
        w = self.weights[:k]
        return w / w.sum(), self.means[:k], self.covariances[:k]


def weighted_seeds(weights: np.ndarray, n: int) -> np.ndarray:
    """Indices of ``n`` particles picked in proportion to weight, deterministically."""
    cdf = np.cumsum(weights)
    cdf /= cdf[-1]
    idx = np.searchsorted(cdf, (np.arange(n) + 0.5) / n, side="right")
    return np.unique(np.minimum(idx, len(weights) - 1))


def fit_belief_gmm(particles: np.ndarray, weights: np.ndarray,
                   bandwidth: float = DEFAULT_BANDWIDTH, **params: Any,
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit the belief GMM to weighted particles: ``(weights, means, covariances)``.

    The mode components come first, heaviest first (``means[0]`` is x̂), then the outlier
    components; the parameters are :func:`fit_belief_mixture`'s.
    """
    g = fit_belief_mixture(particles, weights, bandwidth, **params)
    return g.weights, g.means, g.covariances


def fit_belief_mixture(particles: np.ndarray, weights: np.ndarray,
                       bandwidth: float = DEFAULT_BANDWIDTH, *,
                       init_modes: np.ndarray | None = None,
                       init_covariances: np.ndarray | None = None, n_seeds: int = 32,
                       n_em_iter: int = 7, em_tol: float = 1e-3,
                       covariance_floor: float = DEFAULT_COVARIANCE_FLOOR,
                       far_factor: float = 3.0, far_weight: float = 0.02,
                       min_weight: float = 1e-3, max_iter: int = 6, max_modes: int = 40,
                       merge_radius: float | None = None,
                       outlier_factor: float | None = DEFAULT_OUTLIER_FACTOR,
                       ) -> BeliefGMM:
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
    init_covariances : (M, 3, 3) array, optional
        The covariances of ``init_modes`` (the previous step's components): the densest
        mode within ``merge_radius`` of one starts the EM from that component's mean and
        covariance instead of itself and ``bandwidth^2 I``, so that the EM, like the
        mean-shift, is warm-started and needs few iterations where the belief changed
        little.
    n_seeds : int
        Seeds drawn from the particles in proportion to weight.
    n_em_iter : int
        EM iterations after mean-shift (at most; default 7).
    em_tol : float
        Stop the EM once the weighted mean log-likelihood gains less than this (nats per
        particle) in an iteration (default 1e-3, scikit-learn's ``tol``); 0 runs all
        ``n_em_iter``. Three fixed iterations were not enough at a corner, where the EM
        still moves weight between two hypotheses along the edge (U off by 0.46 nats).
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
    merge_radius : float, optional
        Modes closer than this (m) are one (default ``sqrt(7) * bandwidth``).
    outlier_factor : float or None
        Particles farther than ``outlier_factor * bandwidth`` from every mode become
        outlier components (default 4); None folds them into the modes' EM.

    Returns
    -------
    BeliefGMM
    """
    x = np.asarray(particles, dtype=float)
    w = np.asarray(weights, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or len(w) != len(x):
        raise ValueError("particles must be (N, 3) and weights (N,)")
    keep = w > 1e-9 * w.max()
    x, w = x[keep], w[keep] / w[keep].sum()
    mr = FLAT_RADIUS * bandwidth if merge_radius is None else float(merge_radius)
    seeds = x[weighted_seeds(w, n_seeds)]
    if init_modes is not None and len(init_modes):
        seeds = np.concatenate([np.asarray(init_modes, dtype=float).reshape(-1, 3), seeds])
    modes, dens = weighted_mean_shift(x, w, seeds, bandwidth, max_iter=max_iter,
                                      merge_radius=mr)
    d2 = cdist(x, modes, "sqeuclidean").min(axis=1)
    far = d2 > (far_factor * bandwidth) ** 2
    if w[far].sum() > far_weight:
        wf = w * far
        extra = x[weighted_seeds(wf, max(n_seeds // 2, 1))]
        m2, d2_ = weighted_mean_shift(x, w, extra, bandwidth, max_iter=max_iter,
                                      merge_radius=mr)
        modes = np.concatenate([modes, m2])
        dens = np.concatenate([dens, d2_])
        sel = merge_points(modes, dens, mr)
        modes, dens = modes[sel], dens[sel]
        d2 = None
    if len(modes) > max_modes:  # modes come densest first from each pass
        top = np.argsort(-dens, kind="stable")[:max_modes]
        modes, dens = modes[top], dens[top]
        d2 = None
    reg = covariance_floor ** 2
    out = (np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3, 3)))
    if outlier_factor is not None:
        if d2 is None:  # the modes changed since the distances were taken
            d2 = cdist(x, modes, "sqeuclidean").min(axis=1)
        lone = d2 > (outlier_factor * bandwidth) ** 2
        if lone.any() and not lone.all():
            out = _cube_components(x[lone], w[lone], FLAT_RADIUS * bandwidth, reg)
            x, w = x[~lone], w[~lone]
    k = len(modes)
    pi0 = dens / dens.sum()
    cov0 = np.broadcast_to(bandwidth ** 2 * np.eye(3), (k, 3, 3)).copy()
    mu0 = modes.copy()
    if init_covariances is not None and init_modes is not None and len(init_modes):
        # Warm start: each previous component continues as the densest mode within the
        # merge radius of it, from its own mean and covariance (the EM's fixed point of
        # the last step), so the EM needs few iterations where the belief changed little.
        prev = np.asarray(init_modes, dtype=float).reshape(-1, 3)
        pcov = np.asarray(init_covariances, dtype=float)
        dd = cdist(modes, prev, "sqeuclidean")
        taken = np.zeros(len(prev), dtype=bool)
        for i in np.argsort(-dens, kind="stable"):
            j = int(np.argmin(np.where(taken, np.inf, dd[i])))
            if not taken[j] and dd[i, j] < mr * mr:
                taken[j] = True
                mu0[i], cov0[i] = prev[j], pcov[j]
    pi, mu, cov, _ = weighted_em(x, w, pi0, mu0, cov0, n_iter=n_em_iter, tol=em_tol,
                                 reg_covar=reg, min_weight=min_weight)
    order = np.argsort(-pi, kind="stable")
    pi = pi[order] * w.sum()  # w sums to the mass of the mode components
    return BeliefGMM(np.concatenate([pi, out[0]]), np.concatenate([mu[order], out[1]]),
                     np.concatenate([cov[order], out[2]]), len(pi))


def _cube_components(x: np.ndarray, w: np.ndarray, side: float, reg: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One Gaussian per occupied cube of the given side: weight (its mass), weighted mean,
    weighted covariance + ``reg`` I; heaviest first."""
    cell = np.floor(x / side).astype(np.int64)
    cell -= cell.min(axis=0)
    span = cell.max(axis=0) + 1
    _, lab = np.unique((cell[:, 0] * span[1] + cell[:, 1]) * span[2] + cell[:, 2],
                       return_inverse=True)
    wk, mu, cov = labelled_moments(x, w, lab, int(lab.max()) + 1)
    cov += reg * np.eye(3)
    order = np.argsort(-wk, kind="stable")
    return wk[order], mu[order], cov[order]
