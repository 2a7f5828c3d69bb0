"""EM for a full-covariance Gaussian mixture in any dimension, optionally weighted: the
policy fit's EM (:func:`blindsearch.models.fit.fit_policy`), vectorised over components.

scikit-learn's ``GaussianMixture`` loops over the components in Python and, for each,
forms an (N, d) array of differences in the E-step and again in the M-step; with the fit's
tens of components on thousands of 7-D triples that traffic, not the arithmetic, is its
cost, and it takes no sample weights (the value-weighted EM of the authors' policy
improvement needs them). Here both steps are one matrix product each over the monomials
``phi(x) = (x_a x_b for a <= b, x_a, 1)`` (36 of them in 7-D):

- E-step: ``phi(x) @ c_k`` is the squared Mahalanobis distance of ``x`` to component
  ``k`` (``c_k`` holds the precision's entries, ``-2 P mu`` and ``mu' P mu``): one
  (K, q) x (q, N) product for every component and sample;
- M-step: the sufficient statistics ``sum r``, ``sum r x``, ``sum r x x'`` of every
  component are one (K, N) x (N, q) product with the same monomials; the covariance is
  ``sum r x x' / n_k - mu mu'`` plus ``reg_covar`` on the diagonal (scikit-learn's
  M-step, the same ``10 eps`` added to ``n_k``).

The uncentred moments cost precision where a component is tight and far from the origin:
a covariance entry's rounding error is about ``eps |x|^2`` (1e-15 for standardised data,
which is what the fit passes, against the 1e-6 ``reg_covar`` floor), a squared distance's
``eps |x|^2 / sigma_min^2`` (1e-9 at that floor); the data are centred on their (weighted)
mean first in any case. Far samples sit hundreds of nats below
a component: the exponent is clipped 80 nats below each sample's best component before the
``exp`` (a responsibility below 1.8e-35 is kept at that; numpy's ``exp`` takes a ten times
slower path on underflow), which moves the log-likelihood by less than ``K * 1.8e-35``
relative.

The initialisation is scikit-learn's ``init_params="kmeans"`` (``KMeans`` with
``n_init=1`` and the same ``random_state``, its labels as one-hot responsibilities, one
M-step), and the stopping rule and ``bic`` are scikit-learn's, so from the same
``random_state`` the fit follows scikit-learn's EM to rounding (tests/test_models_em.py:
the same iterations and parameters within 1e-8 on 7-D clusters; the benchmark
``python -m benchmarks --only fit`` compares the two on synthetic policy triples).

The belief summary's EM (:mod:`blindsearch.belief.em`) is the same idea specialised to
3-D: it runs at every belief step on a few hundred particles, where the closed-form 3 x 3
inverse and the per-call overheads matter more than here.
"""

from __future__ import annotations

import warnings

import numpy as np

from blindsearch.errors import BadInput
from blindsearch.models.mixture import _cholesky_each

LOG_2PI = float(np.log(2.0 * np.pi))
_CLIP = -80.0  # nats below a sample's best component (see the module docstring)


def monomials(x: np.ndarray) -> np.ndarray:
    """(N, q) features ``x_a x_b`` (a <= b, off-diagonal ones doubled), ``x_a``, 1, with
    ``q = d (d + 1) / 2 + d + 1``: ``monomials(x) @ c`` is a quadratic form plus a linear
    and a constant term in one product."""
    n, d = x.shape
    iu = np.triu_indices(d)
    f = np.empty((n, iu[0].size + d + 1))
    np.multiply(x[:, iu[0]], x[:, iu[1]], out=f[:, :iu[0].size])
    f[:, :iu[0].size] *= np.where(iu[0] == iu[1], 1.0, 2.0)
    f[:, iu[0].size:-1] = x
    f[:, -1] = 1.0
    return f


def _mahalanobis_coef(means: np.ndarray, precisions: np.ndarray) -> np.ndarray:
    """(q, K): ``monomials(x) @ coef`` = ``(x - mu_k)' P_k (x - mu_k)``."""
    k, d = means.shape
    iu = np.triu_indices(d)
    pm = np.einsum("kab,kb->ka", precisions, means)
    coef = np.empty((iu[0].size + d + 1, k))
    coef[:iu[0].size] = precisions[:, iu[0], iu[1]].T
    coef[iu[0].size:-1] = -2.0 * pm.T
    coef[-1] = np.einsum("ka,ka->k", pm, means)
    return coef


def _precisions(covariances: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Precisions and log-determinants of the covariances (Cholesky; a ValueError naming
    the component whose covariance is not positive definite)."""
    chol = _cholesky_each(covariances)
    d = covariances.shape[-1]
    inv_chol = np.linalg.solve(chol, np.broadcast_to(np.eye(d), covariances.shape))
    precisions = np.einsum("kca,kcb->kab", inv_chol, inv_chol)
    log_det = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
    return precisions, log_det


class WeightedGaussianMixture:
    """Full-covariance Gaussian mixture fitted by EM, with optional sample weights.

    Parameters follow scikit-learn's ``GaussianMixture`` (``covariance_type="full"``,
    ``init_params="kmeans"``); a fit with integer weights equals one on the data with each
    sample repeated that many times.

    Parameters
    ----------
    n_components : int
    tol : float
        Stop when the mean log-likelihood (weighted) changes by less than this.
    reg_covar : float
        Added to every covariance's diagonal.
    max_iter : int
    n_init : int
        Initialisations (k-means starts); the fit of highest likelihood is kept.
    random_state : int or None
        Seeds the k-means starts (as scikit-learn's ``random_state``).
    weights_init, means_init, covariances_init : array, optional
        Start EM from these parameters (all three) instead of k-means.

    Attributes
    ----------
    weights_, means_, covariances_ : the fitted mixture.
    converged_ : bool
    n_iter_ : int
        EM iterations of the kept initialisation.
    lower_bound_ : float
        Its final mean log-likelihood.
    """

    def __init__(self, n_components: int = 1, *, tol: float = 1e-3, reg_covar: float = 1e-6,
                 max_iter: int = 100, n_init: int = 1, random_state: int | None = None,
                 weights_init: np.ndarray | None = None, means_init: np.ndarray | None = None,
                 covariances_init: np.ndarray | None = None) -> None:
        self.n_components = n_components
        self.tol = tol
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.n_init = n_init
        self.random_state = random_state
        self.weights_init = weights_init
        self.means_init = means_init
        self.covariances_init = covariances_init

    def _validate(self, X: np.ndarray, sample_weight: np.ndarray | None
                  ) -> tuple[np.ndarray, np.ndarray]:
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[0] == 0:
            raise BadInput(f"X must be a non-empty 2-D array, got shape {X.shape}")
        if not np.isfinite(X).all():
            raise BadInput("X holds NaN or infinite values")
        if int(self.n_components) < 1 or int(self.n_components) > X.shape[0]:
            raise BadInput(f"n_components={self.n_components} must be in 1..{X.shape[0]} "
                           "(the number of samples)")
        if self.reg_covar < 0 or self.tol < 0 or self.max_iter < 1 or self.n_init < 1:
            raise BadInput("reg_covar and tol must be >= 0, max_iter and n_init >= 1")
        if sample_weight is None:
            w = np.ones(X.shape[0])
        else:
            w = np.asarray(sample_weight, dtype=float)
            if w.shape != (X.shape[0],) or not np.isfinite(w).all() or (w < 0).any():
                raise BadInput(f"sample_weight must be {X.shape[0]} finite values >= 0")
            if not w.sum() > 0:
                raise BadInput("sample_weight sums to 0")
        return X, w

    def fit(self, X: np.ndarray, sample_weight: np.ndarray | None = None
            ) -> WeightedGaussianMixture:
        """Fit the mixture to ``X`` (N, d), each sample weighted by ``sample_weight``
        (N,) (default 1); returns self."""
        X, w = self._validate(X, sample_weight)
        center = np.average(X, axis=0, weights=w)
        Xc = X - center
        F = monomials(Xc)
        FT = np.ascontiguousarray(F.T)
        wsum = float(w.sum())
        given = [self.weights_init, self.means_init, self.covariances_init]
        if any(g is not None for g in given) and not all(g is not None for g in given):
            raise BadInput("weights_init, means_init and covariances_init go together")
        k, d = int(self.n_components), X.shape[1]
        if given[0] is not None and (np.shape(given[0]) != (k,) or np.shape(given[1]) != (k, d)
                                     or np.shape(given[2]) != (k, d, d)):
            raise BadInput(f"weights_init, means_init, covariances_init must have shapes "
                           f"({k},), ({k}, {d}), ({k}, {d}, {d}); got "
                           f"{[np.shape(g) for g in given]}")
        starts = 1 if given[0] is not None else int(self.n_init)
        rs = np.random.RandomState(self.random_state) if not isinstance(
            self.random_state, np.random.RandomState) else self.random_state
        best = None
        for _ in range(starts):
            if given[0] is not None:
                params = (np.asarray(given[0], float) / np.sum(given[0]),
                          np.asarray(given[1], float) - center,
                          np.asarray(given[2], float))
            else:
                params = self._kmeans_start(X, F, w, rs)
            result = self._em(F, FT, w, wsum, *params)
            if best is None or result[3] > best[3]:
                best = result
        weights, means, covs, lower, n_iter, converged = best
        if not converged:
            warnings.warn(f"EM did not converge in {self.max_iter} iterations "
                          f"(K = {self.n_components}); increase max_iter or tol",
                          RuntimeWarning, stacklevel=2)
        self.weights_, self.means_, self.covariances_ = weights, means + center, covs
        self.lower_bound_, self.n_iter_, self.converged_ = lower, n_iter, converged
        return self

    def _kmeans_start(self, X: np.ndarray, F: np.ndarray, w: np.ndarray,
                      rs: np.random.RandomState) -> tuple[np.ndarray, ...]:
        """scikit-learn's k-means initialisation (on the data as given, as scikit-learn
        does): one-hot responsibilities, one M-step."""
        from sklearn.cluster import KMeans

        k = int(self.n_components)
        labels = KMeans(n_clusters=k, n_init=1, random_state=rs).fit(
            X, sample_weight=w).labels_
        resp = np.zeros((k, X.shape[0]))
        resp[labels, np.arange(X.shape[0])] = 1.0
        return self._m_step(resp * w, F)

    def _m_step(self, wresp: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, ...]:
        """Weights, means, covariances from weighted responsibilities (K, N)."""
        d = int(round((np.sqrt(8 * F.shape[1] + 1) - 3) / 2))
        s = wresp @ F  # (K, q): quadratic, linear, total
        nk = s[:, -1] + 10 * np.finfo(float).eps
        means = s[:, -1 - d:-1] / nk[:, None]
        iu = np.triu_indices(d)
        covs = np.empty((nk.size, d, d))
        # (the monomials double the off-diagonal products)
        half = np.where(iu[0] == iu[1], 1.0, 0.5)
        covs[:, iu[0], iu[1]] = s[:, :iu[0].size] * (half / nk[:, None])
        covs[:, iu[1], iu[0]] = covs[:, iu[0], iu[1]]
        covs -= means[:, :, None] * means[:, None, :]
        covs[:, np.arange(d), np.arange(d)] += self.reg_covar
        return nk / nk.sum(), means, covs

    def _log_joint(self, FT: np.ndarray, weights: np.ndarray, means: np.ndarray,
                   covs: np.ndarray) -> np.ndarray:
        """(K, N) log pi_k + log N(x_n | mu_k, Sigma_k)."""
        d = means.shape[1]
        precisions, log_det = _precisions(covs)
        coef = _mahalanobis_coef(means, precisions)
        lp = coef.T @ FT
        np.maximum(lp, 0.0, out=lp)  # rounding can make a distance of ~0 negative
        lp *= -0.5
        lp += (np.log(weights) - 0.5 * (d * LOG_2PI + log_det))[:, None]
        return lp

    def _em(self, F: np.ndarray, FT: np.ndarray, w: np.ndarray, wsum: float,
            weights: np.ndarray, means: np.ndarray, covs: np.ndarray) -> tuple:
        lower, converged, n_iter = -np.inf, False, 0
        while n_iter < int(self.max_iter):
            n_iter += 1
            prev = lower
            resp, ll = _responsibilities(self._log_joint(FT, weights, means, covs))
            lower = float(ll @ w) / wsum
            resp *= w
            weights, means, covs = self._m_step(resp, F)
            if abs(lower - prev) < self.tol:
                converged = True
                break
        # `lower` is the mean log-likelihood before the last M-step, as scikit-learn's
        # lower_bound_ (and its choice among starts)
        return weights, means, covs, lower, n_iter, converged

    def score_samples(self, X: np.ndarray) -> np.ndarray:
        """(N,) log-density of each sample."""
        # centred as in the fit: the mixture's mean is the data's (weighted) mean
        center = self.weights_ @ self.means_
        FT = np.ascontiguousarray(monomials(np.asarray(X, float) - center).T)
        lp = self._log_joint(FT, self.weights_, self.means_ - center, self.covariances_)
        return _responsibilities(lp)[1]

    def score(self, X: np.ndarray, sample_weight: np.ndarray | None = None) -> float:
        """Mean (weighted) log-density of the samples."""
        return float(np.average(self.score_samples(X), weights=sample_weight))

    def n_parameters(self) -> int:
        k, d = self.means_.shape
        return int(k * d * (d + 1) / 2 + k * d + k - 1)

    def bic(self, X: np.ndarray) -> float:
        """Bayesian information criterion (scikit-learn's: lower is better)."""
        n = np.asarray(X).shape[0]
        return float(-2.0 * self.score(X) * n + self.n_parameters() * np.log(n))


def _responsibilities(lp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Responsibilities (K, N) from the log-joint (K, N), in place, and the samples'
    log-densities (N,)."""
    top = lp.max(axis=0)
    lp -= top
    np.maximum(lp, _CLIP, out=lp)
    np.exp(lp, out=lp)
    total = lp.sum(axis=0)
    lp /= total
    return lp, np.log(total) + top

