"""Weighted EM for a full-covariance Gaussian mixture in 3-D (our own; scikit-learn's
``GaussianMixture`` takes no sample weights).

Vectorised: the E-step's log-densities ``log pi_k + log N(x_i | mu_k, Sigma_k)`` for every
component and particle are one (K, 10) x (10, N) matrix product over the monomials
(x_a x_b, x_a, 1), the normaliser folded into the constant monomial's coefficient; the
M-step's sufficient statistics (sum r, sum r x, sum r x x^T) are one (K, N) x (N, 10)
product with the same monomials. The covariances are carried as their six unique entries
and inverted by the adjugate on whole rows (:func:`_coef6`), a dozen array operations for
any K. The M-step matches scikit-learn's (``reg_covar`` added to the diagonal), so with
integer weights it reproduces ``GaussianMixture`` fitted on the replicated data.

Speed (benchmarks/RESULTS.md at e6f6009, section 1e): the particles run along the arrays' fast axis
(the log-sum-exp's reductions over the components are then vectorised: a max over the
short rows of an (N, K) array cost more than the ``exp``), and the exponent is clipped at
-80 before the ``exp``: far particles sit hundreds to thousands of nats below a tight
component, where numpy's ``exp`` takes its underflow path (ten times slower) and the
products with the subnormal results that it returns are slower still.
"""

from __future__ import annotations

import numpy as np

from blindsearch.belief.linalg3 import SYM3_FULL, SYM3_IU, sym3_cofactors

LOG_2PI = float(np.log(2.0 * np.pi))


def _monomials(x: np.ndarray) -> np.ndarray:
    """(N, 10): x0^2, x1^2, x2^2, 2x0x1, 2x0x2, 2x1x2, x0, x1, x2, 1."""
    n = len(x)
    f = np.empty((n, 10))
    f[:, 0:3] = x * x
    f[:, 3] = 2.0 * x[:, 0] * x[:, 1]
    f[:, 4] = 2.0 * x[:, 0] * x[:, 2]
    f[:, 5] = 2.0 * x[:, 1] * x[:, 2]
    f[:, 6:9] = x
    f[:, 9] = 1.0
    return f


def _coef6(means_t: np.ndarray, cov6: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(10, K) coefficients with ``monomials(x) @ coef`` = squared Mahalanobis distances,
    and the (K,) determinants, from the means (3, K) and the covariances' six unique
    entries (6, K) (:func:`~blindsearch.belief.linalg3.sym3_cofactors`' order)."""
    c6, det = sym3_cofactors(cov6)
    coef = np.empty((10, means_t.shape[1]))
    np.divide(c6, det, out=coef[0:6])
    pm = np.einsum("abk,bk->ak", coef[0:6][SYM3_FULL], means_t)  # precision @ mean
    coef[9] = np.einsum("ak,ak->k", pm, means_t)
    np.multiply(pm, -2.0, out=coef[6:9])
    return coef, det


def _maha_coef(means: np.ndarray, covariances: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_coef6` from means (K, 3) and (symmetric) covariances (K, 3, 3)."""
    return _coef6(np.asarray(means, dtype=float).T,
                  np.asarray(covariances, dtype=float)[:, SYM3_IU[0], SYM3_IU[1]].T)


def component_logpdf(x: np.ndarray, means: np.ndarray, covariances: np.ndarray,
                     features: np.ndarray | None = None) -> np.ndarray:
    """(N, K) log N(x_i | mu_k, Sigma_k)."""
    coef, det = _maha_coef(means, covariances)
    f = _monomials(x) if features is None else features
    maha = np.maximum(f @ coef, 0.0)
    return -0.5 * (3.0 * LOG_2PI + np.log(det)[None, :] + maha)


def labelled_moments(x: np.ndarray, w: np.ndarray, lab: np.ndarray, k: int
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-label weighted mass (K,), mean (K, 3) and covariance (K, 3, 3) of points ``x``
    (N, 3) with weights ``w`` (N,) and labels ``lab`` in [0, k) (empty labels: mass 0,
    mean and covariance 0): the hard-assignment M-step, by ``bincount``.

    Each pass is one ``bincount`` over the stacked columns (label + k * column): it adds
    every bin's terms in the particles' order, as one call per column would.
    """
    n = len(lab)
    wx = np.empty((4, n))
    wx[0] = w
    np.multiply(x.T, w, out=wx[1:])
    sums = _column_bincount(lab, wx, k)
    wk = sums[0]
    safe = np.maximum(wk, 1e-300)
    mu = sums[1:].T / safe[:, None]
    d = (x - np.take(mu, lab, axis=0)).T  # a third of mu[lab]'s time
    wd = w * d
    prod = np.empty((6, n))
    np.multiply(wd[SYM3_IU[0]], d[SYM3_IU[1]], out=prod)
    c6 = _column_bincount(lab, prod, k) / safe
    cov = np.empty((k, 3, 3))
    cov[:, SYM3_IU[0], SYM3_IU[1]] = c6.T
    cov[:, SYM3_IU[1], SYM3_IU[0]] = c6.T
    return wk, mu, cov


def _column_bincount(lab: np.ndarray, rows: np.ndarray, k: int) -> np.ndarray:
    """(R, k): ``np.bincount(lab, weights=rows[r], minlength=k)`` for every row r, in one
    call."""
    r = len(rows)
    idx = (lab[None, :] + k * np.arange(r)[:, None]).ravel()
    return np.bincount(idx, weights=rows.ravel(), minlength=r * k).reshape(r, k)


def weighted_em(x: np.ndarray, sample_weights: np.ndarray, weights: np.ndarray,
                means: np.ndarray, covariances: np.ndarray, *, n_iter: int = 3,
                reg_covar: float = 4e-6, tol: float = 0.0, min_weight: float = 0.0
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Run EM on weighted samples, warm-started from the given mixture.

    Parameters
    ----------
    x : (N, 3) array
    sample_weights : (N,) array
        Non-negative; normalised internally.
    weights, means, covariances : (K,), (K, 3), (K, 3, 3)
        The starting mixture.
    n_iter : int
        Number of E+M iterations (at most).
    reg_covar : float
        Added to every covariance's diagonal in the M-step (m^2): the covariance floor.
    tol : float
        Stop early when the mean log-likelihood improves by less than ``tol``.
    min_weight : float
        Components whose weight falls below this are dropped after each M-step.

    Returns
    -------
    weights, means, covariances, mean_loglik
    """
    w = np.asarray(sample_weights, dtype=float)
    w = w / w.sum()
    x = np.asarray(x, dtype=float)
    center = w @ x
    xc = x - center
    pi = np.asarray(weights, dtype=float).copy()
    mu = np.asarray(means, dtype=float) - center
    # Covariances as their six unique entries, (K, 6): symmetric by construction.
    c6 = np.asarray(covariances, dtype=float)[:, SYM3_IU[0], SYM3_IU[1]]
    # (10, N): the E-step's products run over the particles in the fast (contiguous)
    # axis, so the log-sum-exp's reductions over the components are vectorised.
    feats = np.ascontiguousarray(_monomials(xc).T)
    prev = -np.inf
    ll = -np.inf
    for _ in range(max(n_iter, 0)):
        # log pi_k + log N(x_i | k) = coef^T feats: -1/2 Mahalanobis, the normaliser and
        # log pi_k go into the constant monomial's row.
        coef, det = _coef6(mu.T, c6.T)
        coef *= -0.5
        coef[9] += np.log(np.maximum(pi, 1e-300)) - 0.5 * (3.0 * LOG_2PI + np.log(det))
        e = coef.T @ feats  # (K, N)
        # Log-sum-exp and responsibilities from one in-place exp: r_ki = e_ki / sum_k e_ki.
        m = np.max(e, axis=0)
        m[~np.isfinite(m)] = 0.0
        e -= m
        # exp(-80) is 2e-35, nothing next to the column's 1; numpy's exp is ten times
        # slower where it underflows (below -745, where a tight component's Mahalanobis
        # distance puts most far particles), and the products with what underflows to a
        # subnormal number are slower still.
        np.maximum(e, -80.0, out=e)
        np.exp(e, out=e)
        tot = e.sum(axis=0)
        ll = float(w @ (m + np.log(tot)))
        e *= w / tot  # responsibilities times sample weights: columns sum to w_i
        # Sufficient statistics in one product: feats' rows are x_a^2, 2 x_a x_b, x_a, 1.
        st = e @ feats.T  # (K, 10)
        nk = st[:, 9] + 10.0 * np.finfo(float).eps
        mu = st[:, 6:9] / nk[:, None]
        c6 = st[:, 0:6] / nk[:, None]
        c6[:, 3:6] *= 0.5
        # Second moments minus mean outer products (centred data keeps this accurate).
        c6 -= mu[:, SYM3_IU[0]] * mu[:, SYM3_IU[1]]
        c6[:, 0:3] += reg_covar
        pi = nk / nk.sum()
        if min_weight > 0 and np.any(pi < min_weight) and np.any(pi >= min_weight):
            keep = pi >= min_weight
            pi, mu, c6 = pi[keep] / pi[keep].sum(), mu[keep], c6[keep]
        if tol > 0 and abs(ll - prev) < tol:
            break
        prev = ll
    cov = np.empty((len(pi), 3, 3))
    cov[:, SYM3_IU[0], SYM3_IU[1]] = c6
    cov[:, SYM3_IU[1], SYM3_IU[0]] = c6
    return pi, mu + center, cov, ll
