"""Gaussian mixtures with full covariances and cached conditioning.

The policy conditions the same 7-D mixture on the same input dimensions (x̂, U) at every
control step, so everything that depends only on the model and the choice of input
dimensions is computed once per ``in_dims`` and kept (:class:`Conditioner`):

* the Cholesky factor ``L_k`` of each component's input block and its inverse, so the
  input Mahalanobis distances are one matrix product;
* the regression matrices ``A_k = Sigma_oi Sigma_ii^-1`` and the conditional covariances
  ``Sigma_oo - A_k Sigma_io`` (which do not depend on the query);
* the per-component log normalisers of the input marginal.

All of it is stacked into one ``(K (d_in + d_out), d_in)`` matrix, so a single query is
one small matrix-vector product plus a softmax, and a batch of queries is one GEMM per
chunk. The ``gmr`` package instead recomputes K Cholesky factorisations on every call.

Queries are centred on a fixed reference point (the mean of the component means) before
the product: ``L^-1 (x - mu)`` computed as ``L^-1 x - L^-1 mu`` would lose digits when
``|mu|`` is large against the component's spread.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

_LOG_2PI = float(np.log(2.0 * np.pi))
# Queries per chunk in batched evaluation: keeps the (chunk, K (d_in + d_out)) work array
# near 16 MB whatever K is.
_CHUNK_BYTES = 16 * 2**20


def _as_dims(dims: Sequence[int] | np.ndarray, n_dims: int) -> tuple[int, ...]:
    out = tuple(int(d) for d in np.atleast_1d(np.asarray(dims, dtype=np.int64)))
    if not out:
        raise ValueError("at least one dimension is needed")
    if len(set(out)) != len(out):
        raise ValueError(f"repeated dimensions in {out}")
    for d in out:
        if not 0 <= d < n_dims:
            raise ValueError(f"dimension {d} out of range for a {n_dims}-D mixture")
    return out


def _softmax_rows(logp: np.ndarray) -> np.ndarray:
    """Normalise log-weights along the last axis (log-sum-exp, in place where possible)."""
    logp = logp - logp.max(axis=-1, keepdims=True)
    np.exp(logp, out=logp)
    logp /= logp.sum(axis=-1, keepdims=True)
    return logp


def _logsumexp_rows(logp: np.ndarray) -> np.ndarray:
    m = logp.max(axis=-1)
    # A row of -inf everywhere (cannot happen with finite inputs) would give nan: guard it.
    m_safe = np.where(np.isfinite(m), m, 0.0)
    return m_safe + np.log(np.exp(logp - m_safe[..., None]).sum(axis=-1))


class GaussianMixture:
    """A mixture of full-covariance Gaussians, ``sum_k w_k N(x | mu_k, Sigma_k)``.

    Parameters
    ----------
    weights : array_like, shape (K,)
        Non-negative component weights; normalised to sum to one.
    means : array_like, shape (K, D)
        Component means.
    covariances : array_like, shape (K, D, D)
        Symmetric positive definite component covariances.

    Raises
    ------
    ValueError
        On wrong shapes, non-finite values, negative or all-zero weights, or a covariance
        that is not symmetric positive definite (the message names the component).

    Notes
    -----
    The object is immutable in use: the arrays are copied and made read-only, so the
    conditioning cache (:meth:`conditioner`) can never go stale.
    """

    def __init__(self, weights: np.ndarray, means: np.ndarray, covariances: np.ndarray,
                 *, _chol: np.ndarray | None = None):
        w = np.array(weights, dtype=np.float64).reshape(-1)
        mu = np.array(means, dtype=np.float64)
        cov = np.array(covariances, dtype=np.float64)
        if mu.ndim != 2 or mu.shape[0] != w.shape[0]:
            raise ValueError(f"means must be (K, D) with K = {w.shape[0]}, got {mu.shape}")
        k, d = mu.shape
        if cov.shape != (k, d, d):
            raise ValueError(f"covariances must be {(k, d, d)}, got {cov.shape}")
        if k == 0:
            raise ValueError("a mixture needs at least one component")
        for name, arr in (("weights", w), ("means", mu), ("covariances", cov)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} contain non-finite values")
        if np.any(w < 0) or w.sum() <= 0:
            raise ValueError("weights must be non-negative with a positive sum")
        w = w / w.sum()
        if _chol is None:
            scale = np.abs(cov).reshape(k, -1).max(axis=1)
            asym = np.abs(cov - cov.transpose(0, 2, 1)).reshape(k, -1).max(axis=1)
            bad = np.nonzero(asym > 1e-9 * np.maximum(scale, 1e-300))[0]
            if bad.size:
                raise ValueError(f"covariance of component {int(bad[0])} is not symmetric")
            cov = 0.5 * (cov + cov.transpose(0, 2, 1))
            _chol = _cholesky_each(cov)
        self._weights, self._means, self._covariances = w, mu, cov
        self._chol = _chol
        for arr in (w, mu, cov, _chol):
            arr.flags.writeable = False
        self._conditioners: dict[tuple[int, ...], Conditioner] = {}
        self._full: Conditioner | None = None

    # ---- plain properties -------------------------------------------------------------
    @property
    def weights(self) -> np.ndarray:
        """(K,) component weights, summing to one."""
        return self._weights

    @property
    def means(self) -> np.ndarray:
        """(K, D) component means."""
        return self._means

    @property
    def covariances(self) -> np.ndarray:
        """(K, D, D) component covariances."""
        return self._covariances

    @property
    def n_components(self) -> int:
        """K."""
        return self._weights.shape[0]

    @property
    def n_dims(self) -> int:
        """D."""
        return self._means.shape[1]

    def __repr__(self) -> str:
        return f"GaussianMixture(K={self.n_components}, D={self.n_dims})"

    # ---- density ----------------------------------------------------------------------
    def _full_conditioner(self) -> Conditioner:
        # The "conditioner" on all dimensions with no output carries exactly what the
        # joint log-density needs (inverse Cholesky factors, log normalisers).
        if self._full is None:
            self._full = Conditioner(self, tuple(range(self.n_dims)))
        return self._full

    def component_logpdf(self, X: np.ndarray) -> np.ndarray:
        """(N, K) ``log w_k + log N(x_n | mu_k, Sigma_k)``.

        Parameters
        ----------
        X : array_like, shape (N, D) or (D,)
        """
        return self._full_conditioner().log_weights(X)

    def logpdf(self, X: np.ndarray) -> np.ndarray:
        """Log-density at each row of ``X`` (log-sum-exp over components, via Cholesky).

        Parameters
        ----------
        X : array_like, shape (N, D) or (D,)

        Returns
        -------
        numpy.ndarray, shape (N,) (or a float for a single point)
        """
        X = np.asarray(X, dtype=np.float64)
        single = X.ndim == 1
        out = _logsumexp_rows(self.component_logpdf(np.atleast_2d(X)))
        return float(out[0]) if single else out

    def score(self, X: np.ndarray) -> float:
        """Mean log-likelihood per row of ``X`` (the quantity scikit-learn reports)."""
        return float(np.mean(self.logpdf(np.atleast_2d(X))))

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """(N, K) responsibilities of the components for each row of ``X``."""
        return _softmax_rows(self.component_logpdf(np.atleast_2d(X)))

    # ---- sampling and marginals ------------------------------------------------------
    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Draw ``n`` points.

        Parameters
        ----------
        n : int
        rng : numpy.random.Generator
            The only source of randomness.

        Returns
        -------
        numpy.ndarray, shape (n, D)
        """
        comp = rng.choice(self.n_components, size=int(n), p=self._weights)
        z = rng.standard_normal((int(n), self.n_dims))
        return self._means[comp] + np.einsum("nij,nj->ni", self._chol[comp], z)

    def marginal(self, dims: Sequence[int]) -> GaussianMixture:
        """The marginal mixture over ``dims`` (in the order given)."""
        dims = list(_as_dims(dims, self.n_dims))
        cov = self._covariances[:, dims][:, :, dims]
        return GaussianMixture(self._weights, self._means[:, dims], cov)

    # ---- conditioning -----------------------------------------------------------------
    def conditioner(self, in_dims: Sequence[int]) -> Conditioner:
        """The cached :class:`Conditioner` for these input dimensions (built on first use)."""
        key = _as_dims(in_dims, self.n_dims)
        c = self._conditioners.get(key)
        if c is None:
            if len(key) == self.n_dims:
                raise ValueError("conditioning on every dimension leaves nothing to predict")
            c = self._conditioners[key] = Conditioner(self, key)
        return c

    def condition(self, in_dims: Sequence[int], x: np.ndarray) -> GaussianMixture:
        """The conditional mixture ``p(x_out | x_in = x)`` over the other dimensions.

        Parameters
        ----------
        in_dims : sequence of int
            The observed dimensions (the order of ``x``).
        x : array_like, shape (len(in_dims),)

        Returns
        -------
        GaussianMixture
            Over the remaining dimensions in increasing order, with weights
            ``w_k N(x | mu_k,in, Sigma_k,in) / sum_j (...)``, means
            ``mu_k,out + A_k (x - mu_k,in)`` and covariances ``Sigma_k,oo - A_k Sigma_k,io``.
        """
        c = self.conditioner(in_dims)
        w, m = c.evaluate(np.asarray(x, dtype=np.float64).reshape(1, -1))
        return GaussianMixture(w[0], m[0], c.covariances, _chol=c.cholesky)

    def regress(self, in_dims: Sequence[int], X: np.ndarray) -> np.ndarray:
        """Plain GMR: the conditional expectation ``E[x_out | x_in]`` for each query row.

        Parameters
        ----------
        in_dims : sequence of int
        X : array_like, shape (N, len(in_dims)) or (len(in_dims),)

        Returns
        -------
        numpy.ndarray, shape (N, D - len(in_dims)) (or (D - len(in_dims),) for one query)
        """
        return self.conditioner(in_dims).regress(X)


def _cholesky_each(cov: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of each (D, D) block; the error names the failing component."""
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        for k in range(cov.shape[0]):
            try:
                np.linalg.cholesky(cov[k])
            except np.linalg.LinAlgError:
                raise ValueError(
                    f"covariance of component {k} is not positive definite "
                    f"(smallest eigenvalue {np.linalg.eigvalsh(cov[k])[0]:.3g})") from None
        raise


class Conditioner:
    """Everything needed to condition one mixture on fixed input dimensions, precomputed.

    Built by :meth:`GaussianMixture.conditioner`; not meant to be constructed directly.

    Attributes
    ----------
    in_dims, out_dims : tuple of int
    covariances : (K, d_out, d_out) conditional covariances (query independent)
    cholesky : (K, d_out, d_out) their lower Cholesky factors
    """

    def __init__(self, gmm: GaussianMixture, in_dims: tuple[int, ...]):
        n_dims = gmm.n_dims
        self.in_dims = in_dims
        self.out_dims = tuple(d for d in range(n_dims) if d not in in_dims)
        i, o = list(in_dims), list(self.out_dims)
        k = gmm.n_components
        di, do = len(i), len(o)
        mu, cov = gmm.means, gmm.covariances
        s_ii = cov[:, i][:, :, i]
        s_oi = cov[:, o][:, :, i]
        s_oo = cov[:, o][:, :, o]
        l_ii = np.linalg.cholesky(s_ii) if len(i) < n_dims else np.array(gmm._chol)
        # Batched LAPACK solves (one call each for all K): the per-component scipy loop
        # this replaces cost ~0.2 ms per call in overhead alone.
        l_inv = np.linalg.solve(l_ii, np.broadcast_to(np.eye(di), l_ii.shape))
        # A^T = Sigma_ii^-1 Sigma_io (a solve, no explicit inverse).
        a = (np.linalg.solve(s_ii, s_oi.transpose(0, 2, 1)).transpose(0, 2, 1) if do
             else np.empty((k, 0, di)))
        self.center = mu[:, i].mean(axis=0)
        mu_in = mu[:, i] - self.center
        # z_k = L_k^-1 (x - c) - L_k^-1 (mu_k - c); m_k = A_k (x - c) + mu_out_k - A_k (mu_k - c)
        z_off = -np.einsum("kij,kj->ki", l_inv, mu_in)
        m_off = mu[:, o] - np.einsum("kij,kj->ki", a, mu_in)
        self._matrix = np.ascontiguousarray(
            np.concatenate([l_inv.transpose(1, 0, 2).reshape(di * k, di),
                            a.reshape(k * do, di)], axis=0).T)
        # The whitened part is laid out (d_in, K), input-dimension major, so the per-
        # component sum of squares adds d_in contiguous rows of length K (fast), the
        # means part (K, d_out) as the caller wants it.
        self._offset = np.concatenate([z_off.T.reshape(-1), m_off.reshape(-1)])
        self._n_z = k * di
        self._k, self._di, self._do = k, di, do
        self.log_norm = (np.log(np.maximum(gmm.weights, 1e-300)) - 0.5 * di * _LOG_2PI
                         - np.log(np.diagonal(l_ii, axis1=1, axis2=2)).sum(axis=1))
        # A weight of exactly zero must stay zero, not 1e-300.
        self.log_norm[gmm.weights == 0] = -np.inf
        if do:
            cc = s_oo - np.einsum("kij,klj->kil", a, s_oi)
            cc = 0.5 * (cc + cc.transpose(0, 2, 1))
            self.covariances = cc
            self.cholesky = _cholesky_each(cc)
            self.regression = a
        for arr in (self._matrix, self._offset, self.log_norm):
            arr.flags.writeable = False

    @property
    def n_components(self) -> int:
        return self._k

    def _chunk(self) -> int:
        return max(1, _CHUNK_BYTES // (8 * self._matrix.shape[1]))

    def _check(self, X: np.ndarray) -> tuple[np.ndarray, bool]:
        X = np.asarray(X, dtype=np.float64)
        single = X.ndim == 1
        X = np.atleast_2d(X)
        if X.shape[1] != self._di:
            raise ValueError(f"queries must have {self._di} columns (in_dims {self.in_dims}), "
                             f"got {X.shape[1]}")
        return X, single

    def log_weights(self, X: np.ndarray) -> np.ndarray:
        """(N, K) ``log w_k + log N(x_in | mu_k,in, Sigma_k,in)`` (unnormalised log-weights)."""
        X, _ = self._check(X)
        out = np.empty((X.shape[0], self._k))
        step = self._chunk()
        mat_z, off_z = self._matrix[:, :self._n_z], self._offset[:self._n_z]
        for s in range(0, X.shape[0], step):
            z = (X[s:s + step] - self.center) @ mat_z
            z += off_z
            z *= z
            out[s:s + step] = self.log_norm - 0.5 * z.reshape(-1, self._di, self._k).sum(axis=1)
        return out

    def evaluate(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Conditional weights and means for each query.

        Parameters
        ----------
        X : array_like, shape (N, d_in)

        Returns
        -------
        weights : numpy.ndarray, shape (N, K)
        means : numpy.ndarray, shape (N, K, d_out)
        """
        X, _ = self._check(X)
        n, k = X.shape[0], self._k
        w = np.empty((n, k))
        m = np.empty((n, k, self._do))
        step = self._chunk()
        for s in range(0, n, step):
            lw, m[s:s + step] = self._terms(X[s:s + step])
            w[s:s + step] = _softmax_rows(lw)
        return w, m

    def _terms(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For a chunk of queries: the unnormalised log-weights (N, K) and the
        conditional means (N, K, d_out, a view), from one product."""
        y = (X - self.center) @ self._matrix
        y += self._offset
        z = y[:, :self._n_z]
        z *= z
        lw = self.log_norm - 0.5 * z.reshape(-1, self._di, self._k).sum(axis=1)
        return lw, y[:, self._n_z:].reshape(-1, self._k, self._do)

    def evaluate_one(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`evaluate` for one query ``x`` (d_in,), with as little overhead as possible.

        Returns
        -------
        weights : (K,), means : (K, d_out)
        """
        y = (x - self.center) @ self._matrix
        y += self._offset
        z = y[:self._n_z]
        z *= z
        w = z.reshape(self._di, self._k).sum(axis=0)
        w *= -0.5
        w += self.log_norm
        w -= w.max()
        np.exp(w, out=w)
        w /= w.sum()
        return w, y[self._n_z:].reshape(self._k, self._do)

    def regress(self, X: np.ndarray) -> np.ndarray:
        """Plain GMR conditional means ``sum_k w_k(x) m_k(x)``, (N, d_out).

        :meth:`evaluate`'s weights and means without materialising either: the
        unnormalised weights' exponents are clipped at -80 below each row's largest
        (exp(-80) = 2e-35 beside that row's 1, nothing at float64 precision; numpy's exp
        is ~4x slower where it underflows, and a query far from most of the K = 101
        components underflows in ~40 % of them), zero-weight components stay exactly 0,
        and the weighted sum of means is one batched product, divided by the weights' sum
        once per query."""
        X, single = self._check(X)
        out = np.empty((X.shape[0], self._do))
        step = self._chunk()
        dead = ~np.isfinite(self.log_norm)
        for s in range(0, X.shape[0], step):
            lw, m = self._terms(X[s:s + step])
            lw -= lw.max(axis=1, keepdims=True)
            np.maximum(lw, -80.0, out=lw)
            if dead.any():
                lw[:, dead] = -np.inf
            np.exp(lw, out=lw)
            out[s:s + step] = np.matmul(lw[:, None, :], m)[:, 0] / lw.sum(axis=1)[:, None]
        return out[0] if single else out
