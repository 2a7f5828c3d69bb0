"""Bounds on the differential entropy of a Gaussian mixture (Huber et al. 2008).

Upper bound (the paper's eq. 6, the default uncertainty U)::

    H_U = sum_k pi_k (-log pi_k + 1/2 log((2 pi e)^D |Sigma_k|))

Lower bound (Jensen's inequality on the log of the mixture)::

    H_L = -sum_i pi_i log sum_j pi_j N(mu_i; mu_j, Sigma_i + Sigma_j)

Both are in nats. H_U is exact for one component; for K identical components it
exceeds the true entropy by log K. All pairs are evaluated at once with closed-form 3x3
determinants and inverses.
"""

from __future__ import annotations

import numpy as np

from blindsearch.belief.linalg3 import SYM3_IU, det3, sym3_quadform


def entropy_bounds(weights: np.ndarray, means: np.ndarray, covariances: np.ndarray
                   ) -> tuple[float, float]:
    """(lower, upper) bounds on the entropy (nats) of a GMM.

    Parameters
    ----------
    weights : (K,) array
    means : (K, D) array
    covariances : (K, D, D) array

    Returns
    -------
    lower, upper : float
    """
    pi = np.asarray(weights, dtype=float)
    mu = np.asarray(means, dtype=float)
    cov = np.asarray(covariances, dtype=float)
    pi = pi / pi.sum()
    d = mu.shape[1]
    nz = pi > 0
    pi, mu, cov = pi[nz], mu[nz], cov[nz]
    if d == 3:
        logdet = np.log(det3(cov))
    else:
        logdet = np.linalg.slogdet(cov)[1]
    upper = float(np.sum(pi * (-np.log(pi) + 0.5 * (d * np.log(2.0 * np.pi * np.e) + logdet))))
    # N(mu_i; mu_j, S_i + S_j) is symmetric in (i, j): evaluate the upper triangle only.
    k = len(pi)
    iu, ju = np.triu_indices(k)
    diff = mu[iu] - mu[ju]
    if d == 3:
        # the six unique entries of every S_i + S_j, as contiguous (6, P) rows
        e6 = np.ascontiguousarray(cov[:, SYM3_IU[0], SYM3_IU[1]].T)
        maha, sdet = sym3_quadform(e6[:, iu] + e6[:, ju], diff)
        slogdet = np.log(sdet)
    else:
        s = cov[iu] + cov[ju]  # (P, D, D)
        slogdet = np.linalg.slogdet(s)[1]
        maha = np.einsum("pa,pab,pb->p", diff, np.linalg.inv(s), diff)
    logz = np.empty((k, k))
    logz[iu, ju] = -0.5 * (d * np.log(2.0 * np.pi) + slogdet + maha)
    logz[ju, iu] = logz[iu, ju]
    a = logz + np.log(pi)[None, :]
    m = a.max(axis=1, keepdims=True)
    lse = (m + np.log(np.exp(a - m).sum(axis=1, keepdims=True)))[:, 0]
    lower = float(-np.sum(pi * lse))
    return lower, upper
