"""Weighted EM for a full-covariance Gaussian mixture in 3-D (our own; scikit-learn's
``GaussianMixture`` takes no sample weights).

Vectorised: the E-step's log-densities ``log pi_k + log N(x_i | mu_k, Sigma_k)`` for every
particle and component are one (N, 10) x (10, K) matrix product over the monomials
(x_a x_b, x_a, 1), the normaliser folded into the constant monomial's coefficient; the
M-step's sufficient statistics (sum r, sum r x, sum r x x^T) are one (K, N) x (N, 10)
product with the same monomials. Inverses and determinants are closed-form 3x3
(:mod:`linalg3`). The M-step matches scikit-learn's (``reg_covar`` added to the
diagonal), so with integer weights it reproduces ``GaussianMixture`` fitted on the
replicated data.
"""

from __future__ import annotations

import numpy as np

from blindsearch.belief.linalg3 import inv3

LOG_2PI = float(np.log(2.0 * np.pi))
_IU = (np.array([0, 1, 2, 0, 0, 1]), np.array([0, 1, 2, 1, 2, 2]))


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


def _maha_coef(means: np.ndarray, covariances: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(10, K) coefficients with ``monomials(x) @ coef`` = squared Mahalanobis distances,
    and the (K,) determinants."""
    prec, det = inv3(covariances)
    k = len(means)
    coef = np.empty((10, k))
    coef[0:6] = prec[:, _IU[0], _IU[1]].T
    pm = np.einsum("kab,kb->ka", prec, means)
    coef[6:9] = -2.0 * pm.T
    coef[9] = np.einsum("ka,ka->k", pm, means)
    return coef, det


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
    mean and covariance 0): the hard-assignment M-step, by ``bincount``."""
    wk = np.bincount(lab, weights=w, minlength=k)
    safe = np.maximum(wk, 1e-300)
    mu = np.stack([np.bincount(lab, weights=w * x[:, a], minlength=k) for a in range(3)],
                  axis=1) / safe[:, None]
    d = x - mu[lab]
    cov = np.empty((k, 3, 3))
    for a in range(3):
        for b in range(a, 3):
            cov[:, a, b] = cov[:, b, a] = np.bincount(lab, weights=w * d[:, a] * d[:, b],
                                                      minlength=k) / safe
    return wk, mu, cov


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
    cov = np.asarray(covariances, dtype=float).copy()
    feats = _monomials(xc)
    eye = np.eye(3)
    prev = -np.inf
    ll = -np.inf
    for _ in range(max(n_iter, 0)):
        # log pi_k + log N(x_i | k) = feats @ coef: -1/2 Mahalanobis, the normaliser and
        # log pi_k go into the constant monomial's row.
        coef, det = _maha_coef(mu, cov)
        coef *= -0.5
        coef[9] += np.log(np.maximum(pi, 1e-300)) - 0.5 * (3.0 * LOG_2PI + np.log(det))
        e = feats @ coef
        # Log-sum-exp and responsibilities from one in-place exp: r_ik = e_ik / sum_k e_ik.
        m = np.max(e, axis=1, keepdims=True)
        m[~np.isfinite(m)] = 0.0
        e -= m
        np.exp(e, out=e)
        tot = e.sum(axis=1)
        ll = float(w @ (m[:, 0] + np.log(tot)))
        e *= (w / tot)[:, None]  # responsibilities times sample weights: rows sum to w_i
        # Sufficient statistics in one product: feats' columns are x_a^2, 2 x_a x_b, x_a, 1.
        st = e.T @ feats  # (K, 10)
        nk = st[:, 9] + 10.0 * np.finfo(float).eps
        mu = st[:, 6:9] / nk[:, None]
        m6 = st[:, 0:6] / nk[:, None]
        m6[:, 3:6] *= 0.5
        # Second moments minus mean outer products (centred data keeps this accurate).
        cov = np.empty((len(nk), 3, 3))
        cov[:, _IU[0], _IU[1]] = m6
        cov[:, _IU[1], _IU[0]] = m6
        cov -= mu[:, :, None] * mu[:, None, :]
        cov = 0.5 * (cov + np.swapaxes(cov, 1, 2)) + reg_covar * eye
        pi = nk / nk.sum()
        if min_weight > 0 and np.any(pi < min_weight) and np.any(pi >= min_weight):
            keep = pi >= min_weight
            pi, mu, cov = pi[keep] / pi[keep].sum(), mu[keep], cov[keep]
        if tol > 0 and abs(ll - prev) < tol:
            break
        prev = ll
    return pi, mu + center, cov, ll
