"""The belief GMM: modes by weighted mean-shift, weights and covariances by weighted EM.

method.md section 3 and the paper's section V-A: the particle belief is summarised as a
Gaussian mixture whose components sit on the modes of the particle density. Two
summaries, chosen by ``kernel``.

**``kernel="flat"`` (the default)** computes, on the weighted particles, what scikit-learn's
``MeanShift`` + ``GaussianMixture`` compute on a resampled (unweighted) copy of them (the
reference of benchmarks/bench_belief_step.py), at 1/150 to 1/1100 of its cost:

* particles expected to have fewer than ``prune`` (0.1) copies in a resampled set of the
  same size are dropped: there they would almost never appear, here each would become a
  centre of its own;
* flat-kernel mean-shift of radius ``sqrt(7) * bandwidth`` (7.9 cm). ``MeanShift`` seeds
  at every point; we seed at the weighted mean of every occupied cube of side
  ``cell_size`` radii (2 cm; doubled while there are more than ``max_seeds`` (128) cubes,
  i.e. while the belief is spread through the air), and at the previous step's modes.
  Every seed climbs until it moves less than 1e-3 radii (``MeanShift``'s rule; seeds that
  meet climb on as one); centres closer than the radius are suppressed, densest first
  (``MeanShift``'s rule). At most ``max_modes`` (40) centres heavier than ``min_weight``
  are kept, the densest;
* every centre is a component, light ones included (an isolated particle is a component
  of its own, as in ``MeanShift``);
* our weighted EM starts as ``GaussianMixture`` does: means at the centres, weights and
  covariances from a hard partition (``GaussianMixture``'s are k-means labels; ours each
  particle's nearest centre), until the mean log-likelihood gains less than ``em_tol``,
  at most ``n_em_iter`` (20) iterations. Along a stretch of edge the likelihood is nearly
  flat in where the components sit, so the EM stops close to where it started and the
  start decides the result: from the last step's components (``em_init="warm"``) the
  summary disagreed with the reference in 23 % of 30 snapshots on an edge, from the
  partition in 15 %, while two draws of the reference disagreed in 17 %;
* the modes are the components heavier than ``min_weight`` (0.1 %).

**``kernel="gaussian"``** (the alternative), our own summary:

* seeds: ``n_seeds`` particles picked deterministically in proportion to their weight
  (systematic selection with offset 1/2, so no random stream is consumed), plus the
  previous step's modes (warm start: the belief moves little per step);
* Gaussian-kernel mean-shift of standard deviation ``bandwidth`` (at most 6 iterations);
  a second pass is seeded from the particles farther than ``far_factor * bandwidth`` from
  every mode when they carry more than ``far_weight`` of the mass, so that a long tail
  (e.g. along an edge) is not folded into the heaviest component;
* modes closer than ``merge_radius`` are one mode; the default, ``sqrt(7) * bandwidth``,
  is the radius of the flat kernel that smooths as much as our Gaussian one (per-axis
  variance r^2 / 7 in 3-D), which is also the radius within which scikit-learn's
  ``MeanShift`` suppresses near-duplicate centres (merged at half a bandwidth, the bumps
  of a flat ridge along an edge became a chain of overlapping components whose entropy
  upper bound overstated U by up to a nat); at most ``max_modes`` modes (the densest);
* **outliers**: particles farther than ``outlier_factor * bandwidth`` from every mode take
  no part in the EM of the mode components; they are grouped in cubes of side
  ``sqrt(7) * bandwidth``, each cube a component of its own (weighted mean and
  covariance, plus the floor), as ``MeanShift`` leaves isolated points as clusters of
  their own (folded into the nearest mode, the 0.1 % of mass that the uniform re-draws
  leave far from everything inflates that mode's covariance by an order of magnitude in
  volume and U by up to 2.4 nats);
* EM starts from the modes with weights in proportion to the kernel density at each mode;
  a mode near one of the previous step's components starts from that component's mean
  and covariance (warm start), a new one from itself with ``bandwidth^2 I``; it runs
  until converged (``em_tol``, at most ``n_em_iter`` (7) iterations), adds
  ``covariance_floor^2`` to every covariance's diagonal (a component cannot be tighter
  than the filter can resolve; it also bounds U below), and drops components lighter
  than ``min_weight``.

Why the flat kernel is the default (benchmarks/RESULTS.md at e6f6009, sections 1d-1f;
docs/belief.md): it meets the agreement tolerances with the reference wherever the
reference reproduces itself (22 of 23 snapshots; the Gaussian summary 11 of 29); it costs
the closed loop about what the Gaussian summary does (1.08x a control period); it recovers
from a wrong belief as often (11 of 24 seeds) and localises nearly as often (38 of 40
against 39). In the closed loop's air-teleport scenario with the *greedy* baseline it
recovered in 0 of 16 seeds (the Gaussian summary in 3): greedy, aiming at the block from
an x̂ that sits anywhere in a belief spread through the air, recovers only by chance, with
either summary; the paper's experiment is the learned policy's.

The result lists the mode components first, heaviest first, so ``means[0]`` is x̂, then
the other components, heaviest first (:class:`BeliefGMM` says how many are modes).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.distance import cdist

from blindsearch.belief.em import labelled_moments, weighted_em
from blindsearch.belief.meanshift import cell_keys, merge_points, weighted_mean_shift

DEFAULT_BANDWIDTH = 0.03
"""Mean-shift bandwidth (m): the Gaussian kernel's standard deviation; above the filter's
resolution, below the table's size. Modes closer than sqrt(7) of it (7.9 cm) are one."""

KERNELS = ("flat", "gaussian")
"""The belief summaries :func:`fit_belief_mixture` knows."""

DEFAULT_KERNEL = "flat"
"""The belief summary's algorithm: scikit-learn's MeanShift + GaussianMixture on the
weighted particles (``"flat"``), or our Gaussian-kernel summary (``"gaussian"``)."""

DEFAULT_COVARIANCE_FLOOR = 0.002
"""Smallest standard deviation (m) of a belief component, added in quadrature."""

FLAT_RADIUS = float(np.sqrt(7.0))
"""The radius (in bandwidths) of the flat kernel with our Gaussian kernel's smoothing: the
default merge radius and the side of the outlier cubes."""

DEFAULT_OUTLIER_FACTOR = 4.0
"""Particles farther than this many bandwidths from every mode are outliers."""


@dataclass(frozen=True)
class BeliefGMM:
    """A fitted belief GMM: mode components first (heaviest first), then the rest.

    Attributes
    ----------
    weights : (K,) array
        Sum to one over all K components.
    means : (K, 3) array
    covariances : (K, 3, 3) array
    n_modes : int
        The first ``n_modes`` components sit on modes of the particle density; the rest
        hold the outlying particles (Gaussian kernel: cubes of them; flat kernel: the
        components lighter than ``min_weight``).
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
                       init_covariances: np.ndarray | None = None,
                       kernel: str = DEFAULT_KERNEL, cell_size: float = 0.25,
                       max_seeds: int = 128, prune: float = 0.1, em_init: str = "labels",
                       mean_shift_tol: float = 1e-3,
                       n_seeds: int = 32,
                       n_em_iter: int | None = None, em_tol: float = 1e-3,
                       covariance_floor: float = DEFAULT_COVARIANCE_FLOOR,
                       far_factor: float = 3.0, far_weight: float = 0.02,
                       min_weight: float = 1e-3, max_iter: int | None = None,
                       max_modes: int = 40, merge_radius: float | None = None,
                       outlier_factor: float | None = DEFAULT_OUTLIER_FACTOR,
                       ) -> BeliefGMM:
    """Fit the belief GMM to weighted particles (the module docstring says how).

    Parameters
    ----------
    particles : (N, 3) array
    weights : (N,) array
        Non-negative (normalised internally).
    bandwidth : float
        Smoothing, metres (default 0.03): the Gaussian kernel's standard deviation; the
        flat kernel's radius is ``sqrt(7)`` of it. "Modes within half a bandwidth" is
        the agreement tolerance of the benchmarks.
    init_modes : (M, 3) array, optional
        Extra mean-shift seeds, typically the previous step's modes (warm start).
    init_covariances : (M, 3, 3) array, optional
        The covariances of ``init_modes``; used by ``em_init="warm"`` (and the Gaussian
        kernel): the densest mode within ``merge_radius`` of one starts the EM from that
        component's mean and covariance.
    kernel : {"flat", "gaussian"}
        The mean-shift kernel and with it the algorithm (module docstring; default
        ``"flat"``, :data:`DEFAULT_KERNEL`).
    cell_size : float
        Flat kernel: side of the seeding cubes, in radii (default 0.25: 2 cm).
    max_seeds : int
        Flat kernel: the cubes are doubled in size until there are at most this many.
    prune : float
        Flat kernel: particles of weight below ``prune / N`` are dropped (default 0.1).
    em_init : {"labels", "warm", "cold"}
        Flat kernel: the EM's start: the nearest-centre partition's weights and
        covariances (default), the previous components (``init_covariances``), or
        ``bandwidth^2 I`` with weights from the density.
    mean_shift_tol : float
        Flat kernel: a seed stops once it moves less than this many radii (default 1e-3,
        ``MeanShift``'s).
    n_seeds : int
        Gaussian kernel: seeds drawn from the particles in proportion to weight.
    n_em_iter : int
        EM iterations (at most; default 7 for the Gaussian kernel, 20 for the flat one).
    em_tol : float
        Stop the EM once the weighted mean log-likelihood gains less than this (nats per
        particle) in an iteration (default 1e-3, scikit-learn's ``tol``); 0 runs all
        ``n_em_iter``.
    covariance_floor : float
        Standard deviation (m) added in quadrature to every component (default 2 mm).
    far_factor, far_weight : float
        Gaussian kernel: second-pass trigger, mass farther than ``far_factor *
        bandwidth`` from every mode exceeding ``far_weight``.
    min_weight : float
        Components heavier than this are modes (flat kernel); lighter ones are dropped
        (Gaussian kernel).
    max_iter : int, optional
        Mean-shift iteration cap (default 300 for the flat kernel, ``MeanShift``'s; 6 for
        the Gaussian one, whose seeds are warm-started).
    max_modes : int
        At most this many modes (the densest) start the EM (default 40).
    merge_radius : float, optional
        Centres closer than this (m) are one (default ``sqrt(7) * bandwidth``).
    outlier_factor : float or None
        Gaussian kernel: particles farther than ``outlier_factor * bandwidth`` from every
        mode become cube components (default 4); None folds them into the modes' EM.

    Returns
    -------
    BeliefGMM
    """
    x = np.asarray(particles, dtype=float)
    w = np.asarray(weights, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or len(w) != len(x):
        raise ValueError("particles must be (N, 3) and weights (N,)")
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be 'flat' or 'gaussian', not {kernel!r}")
    if em_init not in ("labels", "warm", "cold"):
        raise ValueError(f"em_init must be 'labels', 'warm' or 'cold', not {em_init!r}")
    # The floor is what keeps a component of identical (resampled, motionless) or
    # coplanar (on the table top) particles non-singular and U finite: without it that
    # belief crashed the fit or gave U = -inf.
    if not (np.isfinite(covariance_floor) and covariance_floor > 0):
        raise ValueError(f"covariance_floor must be positive and finite, got {covariance_floor}")
    if not (np.isfinite(bandwidth) and bandwidth > 0):
        raise ValueError(f"bandwidth must be positive and finite, got {bandwidth}")
    if len(x) == 0 or not np.all(np.isfinite(x)):
        raise ValueError("particles must be finite, at least one")
    if not (np.all(np.isfinite(w)) and np.all(w >= 0) and w.sum() > 0):
        raise ValueError("weights must be finite and non-negative with a positive sum")
    flat = kernel == "flat"
    keep = w > (prune * w.sum() / len(w) if flat else 1e-9 * w.max())
    # np.compress: a third of the time of x[keep] on (N, 3) rows.
    x, w = np.compress(keep, x, axis=0), w[keep] / w[keep].sum()
    radius = FLAT_RADIUS * bandwidth
    mr = radius if merge_radius is None else float(merge_radius)
    prev = None
    if init_modes is not None and len(init_modes):
        prev = np.asarray(init_modes, dtype=float).reshape(-1, 3)
    reg = covariance_floor ** 2
    fixed = (np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3, 3)))
    if n_em_iter is None:
        n_em_iter = 20 if flat else 7
    x_em, w_em = x, w  # the EM's particles
    if flat:
        modes, dens = _flat_modes(x, w, radius, mr, cell_size, max_seeds, prev,
                                  300 if max_iter is None else max_iter, mean_shift_tol,
                                  min_weight, max_modes)
    else:
        modes, dens = _gaussian_modes(x, w, bandwidth, mr, n_seeds, prev,
                                      6 if max_iter is None else max_iter, far_factor,
                                      far_weight, max_modes)
        if outlier_factor is not None:
            d2 = cdist(x, modes, "sqeuclidean").min(axis=1)
            lone = d2 > (outlier_factor * bandwidth) ** 2
            if lone.any() and not lone.all():
                fixed = _cube_components(x[lone], w[lone], radius, reg)
                x_em, w_em = x[~lone], w[~lone]
    k = len(modes)
    mu0 = modes.copy()
    if flat and em_init == "labels":
        # scikit-learn's start: weights and covariances of a hard partition (its k-means
        # labels; here each particle's nearest centre), means at the centres. Along a
        # ridge the likelihood is nearly flat and the EM stops (em_tol) close to where it
        # started, so the start decides where the components end.
        lab = np.argmin(cdist(x_em, modes, "sqeuclidean"), axis=1)
        pi0, _, cov0 = labelled_moments(x_em, w_em, lab, k)
        cov0 += reg * np.eye(3)
        empty = pi0 <= 0
        cov0[empty] = bandwidth ** 2 * np.eye(3)
        pi0 = np.maximum(pi0, 1e-12)
        pi0 /= pi0.sum()
    else:
        pi0 = dens / dens.sum()
        cov0 = np.broadcast_to(bandwidth ** 2 * np.eye(3), (k, 3, 3)).copy()
    if init_covariances is not None and prev is not None and (not flat or em_init == "warm"):
        # Warm start: each previous component continues as the densest mode within the
        # merge radius of it, from its own mean and covariance (the EM's fixed point of
        # the last step), so the EM needs few iterations where the belief changed little.
        pcov = np.asarray(init_covariances, dtype=float)
        dd = cdist(modes, prev, "sqeuclidean")
        taken = np.zeros(len(prev), dtype=bool)
        for i in np.argsort(-dens, kind="stable"):
            j = int(np.argmin(np.where(taken, np.inf, dd[i])))
            if not taken[j] and dd[i, j] < mr * mr:
                taken[j] = True
                mu0[i], cov0[i] = prev[j], pcov[j]
    # With the flat kernel every centre stays a component, light ones included: an
    # isolated particle is a centre of its own, as in MeanShift (folded into a mode, the
    # re-draws far from everything inflate its covariance, and U, by up to 2.4 nats).
    pi, mu, cov, _ = weighted_em(x_em, w_em, pi0, mu0, cov0, n_iter=n_em_iter, tol=em_tol,
                                 reg_covar=reg, min_weight=0.0 if flat else min_weight)
    pi = pi * w_em.sum()  # the EM's particles carry this much of the mass
    # The modes (with the flat kernel, the EM components heavier than min_weight) first,
    # heaviest first; then the rest (light centres, outlier cubes), heaviest first.
    wk = np.concatenate([pi, fixed[0]])
    mk = np.concatenate([mu, fixed[1]])
    ck = np.concatenate([cov, fixed[2]])
    is_mode = np.zeros(len(wk), dtype=bool)
    is_mode[:len(pi)] = pi > min_weight if flat else True
    if not is_mode.any():
        is_mode[int(np.argmax(pi))] = True
    order = np.concatenate([np.flatnonzero(is_mode)[np.argsort(-wk[is_mode], kind="stable")],
                            np.flatnonzero(~is_mode)[np.argsort(-wk[~is_mode],
                                                                kind="stable")]])
    return BeliefGMM(wk[order], mk[order], ck[order], int(is_mode.sum()))


def _flat_modes(x: np.ndarray, w: np.ndarray, radius: float, merge_radius: float,
                cell_size: float, max_seeds: int, prev: np.ndarray | None, max_iter: int,
                tol: float, min_weight: float, max_modes: int
                ) -> tuple[np.ndarray, np.ndarray]:
    """scikit-learn's ``MeanShift`` on weighted particles: the centres, densest first,
    and the mass within ``radius`` of each.

    Every occupied cube of side ``cell_size * radius`` (doubled until there are at most
    ``max_seeds`` cubes) seeds at its particles' weighted mean, and so do the previous
    modes; each seed climbs the flat kernel until it moves less than ``tol * radius``
    (``MeanShift``'s rule at the default 1e-3); the centres are suppressed within
    ``merge_radius``, densest first. ``MeanShift`` seeds at every point: the cubes (2 cm
    by default) give the same centres at a fraction of the cost, because seeds that close
    climb to the same centre or to centres that the suppression merges.
    """
    side = cell_size * radius
    lab, k = _cells(x, side)
    while k > max_seeds:
        side *= 2.0
        lab, k = _cells(x, side)
    seeds = labelled_moments(x, w, lab, k)[1]
    if prev is not None:
        seeds = np.concatenate([prev, seeds])
    centres, dens = weighted_mean_shift(x, w, seeds, radius, kernel="flat",
                                        max_iter=max_iter, tol=tol,
                                        merge_radius=merge_radius, merge_seeds=False)
    if np.count_nonzero(dens >= min_weight) > max_modes:
        # Spread through the air, the density has a bump every few centimetres, all of
        # them noise: the densest max_modes start the EM (their particles take the rest).
        centres, dens = centres[:max_modes], dens[:max_modes]
    return centres, dens


def _gaussian_modes(x: np.ndarray, w: np.ndarray, bandwidth: float, merge_radius: float,
                    n_seeds: int, prev: np.ndarray | None, max_iter: int, far_factor: float,
                    far_weight: float, max_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """The Gaussian-kernel modes from ``n_seeds`` weighted seeds (plus the previous
    modes), with a second pass for far mass, at most ``max_modes`` of them."""
    seeds = x[weighted_seeds(w, n_seeds)]
    if prev is not None:
        seeds = np.concatenate([prev, seeds])
    modes, dens = weighted_mean_shift(x, w, seeds, bandwidth, max_iter=max_iter,
                                      merge_radius=merge_radius)
    d2 = cdist(x, modes, "sqeuclidean").min(axis=1)
    far = d2 > (far_factor * bandwidth) ** 2
    if w[far].sum() > far_weight:
        extra = x[weighted_seeds(w * far, max(n_seeds // 2, 1))]
        m2, d2_ = weighted_mean_shift(x, w, extra, bandwidth, max_iter=max_iter,
                                      merge_radius=merge_radius)
        modes = np.concatenate([modes, m2])
        dens = np.concatenate([dens, d2_])
        sel = merge_points(modes, dens, merge_radius)
        modes, dens = modes[sel], dens[sel]
    if len(modes) > max_modes:  # the densest
        top = np.argsort(-dens, kind="stable")[:max_modes]
        modes, dens = modes[top], dens[top]
    return modes, dens


def _cells(x: np.ndarray, side: float) -> tuple[np.ndarray, int]:
    """Each point's cube label in [0, k) and the number k of occupied cubes."""
    _, lab = np.unique(cell_keys(np.floor(x / side)), return_inverse=True)
    return lab, int(lab.max()) + 1


def _cube_components(x: np.ndarray, w: np.ndarray, side: float, reg: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One Gaussian per occupied cube of the given side: weight (its mass), weighted mean,
    weighted covariance + ``reg`` I; heaviest first."""
    wk, mu, cov = labelled_moments(x, w, *_cells(x, side))
    cov += reg * np.eye(3)
    order = np.argsort(-wk, kind="stable")
    return wk[order], mu[order], cov[order]
