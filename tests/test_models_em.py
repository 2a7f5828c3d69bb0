"""The policy fit's EM (blindsearch.models.em) against scikit-learn's GaussianMixture, the
algorithm it vectorises: the same k-means start, the same iterations, the same optimum."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from sklearn.mixture import GaussianMixture as SkGMM

from blindsearch.errors import BadInput
from blindsearch.models.em import WeightedGaussianMixture, monomials

PARAMS = ("weights_", "means_", "covariances_")


def blobs(seed: int, n: int = 1500, k: int = 6, d: int = 7) -> np.ndarray:
    """Anisotropic 7-D clusters of different sizes and spreads, some tight (the policy
    triples' kind: unit directions, positions, U)."""
    rng = np.random.default_rng(seed)
    sizes = rng.multinomial(n, rng.dirichlet(np.full(k, 2.0)))
    parts = []
    for j, m in enumerate(sizes):
        a = rng.normal(size=(d, d)) * rng.uniform(0.02, 0.5, size=d)
        parts.append(rng.normal(size=(m, d)) @ a + rng.normal(scale=2.0, size=d) * (j + 1) / k)
    return rng.permutation(np.concatenate(parts))


def sklearn_fit(X: np.ndarray, k: int, seed: int, **kw) -> SkGMM:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return SkGMM(k, covariance_type="full", reg_covar=1e-6, random_state=seed, **kw).fit(X)


def ours(X: np.ndarray, k: int, seed: int | None = None, w: np.ndarray | None = None,
         **kw) -> WeightedGaussianMixture:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return WeightedGaussianMixture(k, random_state=seed, **kw).fit(X, w)


def max_diff(a, b) -> float:
    return max(float(np.abs(getattr(a, f) - getattr(b, f)).max()) for f in PARAMS)


def test_monomials_give_the_quadratic_form():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 7))
    a = rng.normal(size=(7, 7))
    p = a @ a.T
    iu = np.triu_indices(7)
    coef = p[iu]
    direct = np.einsum("na,ab,nb->n", x, p, x)
    assert np.allclose(monomials(x)[:, :iu[0].size] @ coef, direct, rtol=1e-12)
    assert np.array_equal(monomials(x)[:, -1], np.ones(50))


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("k", [1, 3, 8, 20])
def test_follows_scikit_learns_em_from_the_same_kmeans_start(seed, k):
    X = blobs(seed)
    a, b = sklearn_fit(X, k, seed), ours(X, k, seed)
    assert b.n_iter_ == a.n_iter_ and b.converged_ == a.converged_
    assert max_diff(a, b) < 1e-8
    assert b.lower_bound_ == pytest.approx(a.lower_bound_, abs=1e-10)
    assert b.score(X) == pytest.approx(a.score(X), abs=1e-10)
    assert b.bic(X) == pytest.approx(a.bic(X), rel=1e-12, abs=1e-6)


def test_n_init_keeps_the_best_start_as_scikit_learn_does():
    X = blobs(7, k=8)
    a, b = sklearn_fit(X, 8, 3, n_init=4), ours(X, 8, 3, n_init=4)
    assert max_diff(a, b) < 1e-8
    assert b.lower_bound_ == pytest.approx(a.lower_bound_, abs=1e-10)


def test_from_given_parameters_as_scikit_learns_init():
    X = blobs(2, n=3000, k=10)
    start = sklearn_fit(X, 10, 0, max_iter=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = SkGMM(10, covariance_type="full", reg_covar=1e-6, weights_init=start.weights_,
                  means_init=start.means_, precisions_init=np.linalg.inv(start.covariances_),
                  max_iter=200, tol=1e-6).fit(X)
    b = ours(X, 10, weights_init=start.weights_, means_init=start.means_,
             covariances_init=start.covariances_, max_iter=200, tol=1e-6)
    assert b.n_iter_ == a.n_iter_
    assert max_diff(a, b) < 1e-8


def test_integer_weights_equal_repeated_samples():
    """The exact reference for the weighted EM: a weight of m is the sample m times."""
    rng = np.random.default_rng(4)
    X = blobs(4, n=600, k=4)
    m = rng.integers(0, 4, size=len(X))
    start = sklearn_fit(X, 4, 1, max_iter=1)
    init = dict(weights_init=start.weights_, means_init=start.means_,
                covariances_init=start.covariances_, max_iter=300, tol=1e-9)
    w = ours(X, 4, w=m.astype(float), **init)
    rep = ours(np.repeat(X, m, axis=0), 4, **init)
    assert w.n_iter_ == rep.n_iter_
    assert max_diff(w, rep) < 1e-9
    # and a non-integer rescaling of every weight changes nothing
    w2 = ours(X, 4, w=m * 0.37, **init)
    assert max_diff(w, w2) < 1e-9


def test_one_dimension_scaled_by_1e4_and_offset():
    """Uncentred moments would lose the small dimensions' covariances to cancellation if
    the data were not centred; from the mapped start, the fit is equivariant under the
    affine map (reg_covar 0: a fixed regulariser is not)."""
    X = blobs(5, k=5)
    s = np.ones(7)
    s[0] = 1e4
    off = np.r_[3e5, np.zeros(6)]
    big = X * s + off
    st = sklearn_fit(X, 5, 2, max_iter=1)
    a = ours(X, 5, weights_init=st.weights_, means_init=st.means_,
             covariances_init=st.covariances_, reg_covar=0.0, tol=1e-8)
    b = ours(big, 5, weights_init=st.weights_, means_init=st.means_ * s + off,
             covariances_init=st.covariances_ * np.outer(s, s), reg_covar=0.0, tol=1e-8)
    assert b.n_iter_ == a.n_iter_
    assert np.allclose(b.weights_, a.weights_, atol=1e-9)
    assert np.allclose((b.means_ - off) / s, a.means_, atol=1e-9)
    assert np.allclose(b.covariances_ / np.outer(s, s), a.covariances_, atol=1e-9)
    # and it still follows scikit-learn there, from the k-means start
    c, d = sklearn_fit(big, 5, 2), ours(big, 5, 2)
    assert d.n_iter_ == c.n_iter_
    assert np.abs((d.means_ - c.means_) / s).max() < 1e-8
    assert np.abs((d.covariances_ - c.covariances_) / np.outer(s, s)).max() < 1e-8


def test_every_iteration_raises_the_likelihood():
    X = blobs(6, k=8)
    prev = -np.inf
    for it in (1, 2, 3, 5, 8, 13):
        g = ours(X, 8, 0, max_iter=it, tol=0.0)
        score = g.score(X)
        assert score >= prev - 1e-12
        prev = score


def test_bad_input_is_refused_with_a_clear_message():
    X = blobs(0, n=50)
    with pytest.raises(BadInput, match="n_components"):
        WeightedGaussianMixture(60).fit(X)
    with pytest.raises(BadInput, match="NaN"):
        WeightedGaussianMixture(2).fit(np.where(X == X.max(), np.nan, X))
    with pytest.raises(BadInput, match="sample_weight"):
        WeightedGaussianMixture(2).fit(X, -np.ones(len(X)))
    with pytest.raises(BadInput, match="sums to 0"):
        WeightedGaussianMixture(2).fit(X, np.zeros(len(X)))
    with pytest.raises(BadInput, match="go together"):
        WeightedGaussianMixture(2, means_init=X[:2]).fit(X)
    with pytest.raises(BadInput, match="shapes"):
        WeightedGaussianMixture(2, weights_init=np.ones(3) / 3, means_init=X[:3],
                                covariances_init=np.stack([np.eye(7)] * 3)).fit(X)


def test_a_collapsed_component_is_named_in_the_error():
    """Three distinct points repeated, K = 3, no regularisation: each component collapses
    on one point and its covariance is singular."""
    X = np.repeat(np.eye(3, 7), 20, axis=0)
    with pytest.raises(ValueError, match="component 0 is not positive definite"):
        WeightedGaussianMixture(3, reg_covar=0.0, random_state=0).fit(X)
