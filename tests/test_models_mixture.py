"""GaussianMixture: density, sampling, marginals, cached conditioning, vs independent references."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import multivariate_normal

from blindsearch.models import GaussianMixture


def random_gmm(rng: np.random.Generator, k: int, d: int, spread: float = 1.0) -> GaussianMixture:
    w = rng.dirichlet(np.ones(k))
    mu = rng.normal(scale=spread, size=(k, d))
    a = rng.normal(size=(k, d, d))
    cov = a @ a.transpose(0, 2, 1) / d + 0.05 * np.eye(d)
    return GaussianMixture(w, mu, cov)


def test_single_gaussian_conditioning_is_the_closed_form():
    rng = np.random.default_rng(1)
    d = 5
    a = rng.normal(size=(d, d))
    cov = a @ a.T + 0.1 * np.eye(d)
    mu = rng.normal(size=d)
    g = GaussianMixture([1.0], mu[None], cov[None])
    i, o = [1, 3], [0, 2, 4]
    x = rng.normal(size=2)
    s_ii, s_oi, s_oo = cov[np.ix_(i, i)], cov[np.ix_(o, i)], cov[np.ix_(o, o)]
    want_mean = mu[o] + s_oi @ np.linalg.solve(s_ii, x - mu[i])
    want_cov = s_oo - s_oi @ np.linalg.solve(s_ii, s_oi.T)
    c = g.condition(i, x)
    assert c.n_components == 1 and c.weights[0] == pytest.approx(1.0)
    np.testing.assert_allclose(c.means[0], want_mean, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(c.covariances[0], want_cov, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(g.regress(i, x), want_mean, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_regress_and_condition_match_the_gmr_package(seed):
    gmr = pytest.importorskip("gmr")
    rng = np.random.default_rng(seed)
    k, d = int(rng.integers(1, 25)), 7
    g = random_gmm(rng, k, d)
    in_dims = np.sort(rng.choice(d, size=int(rng.integers(1, d)), replace=False))
    ref = gmr.GMM(n_components=k, priors=g.weights, means=g.means, covariances=g.covariances)
    X = rng.normal(size=(300, in_dims.size))
    np.testing.assert_allclose(g.regress(in_dims, X), ref.predict(in_dims, X),
                               rtol=1e-9, atol=1e-9)
    x = X[0]
    mine, theirs = g.condition(in_dims, x), ref.condition(in_dims, x)
    np.testing.assert_allclose(mine.weights, theirs.priors, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(mine.means, theirs.means, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(mine.covariances, theirs.covariances, rtol=1e-9, atol=1e-9)


def test_logpdf_matches_scipy_and_sklearn_conventions():
    rng = np.random.default_rng(3)
    g = random_gmm(rng, 6, 4)
    X = rng.normal(size=(50, 4))
    ref = np.log(sum(g.weights[k] * multivariate_normal(g.means[k], g.covariances[k]).pdf(X)
                     for k in range(6)))
    np.testing.assert_allclose(g.logpdf(X), ref, rtol=1e-11)
    assert g.logpdf(X[0]) == pytest.approx(ref[0], rel=1e-11)
    assert g.score(X) == pytest.approx(ref.mean(), rel=1e-11)
    resp = g.predict_proba(X)
    np.testing.assert_allclose(resp.sum(axis=1), 1.0)


def test_logpdf_far_from_every_component_stays_finite():
    g = GaussianMixture([0.5, 0.5], [[0.0, 0.0], [1.0, 0.0]], [np.eye(2) * 1e-4] * 2)
    # exp() of the component terms underflows to 0 here; log-sum-exp must not.
    lp = g.logpdf(np.array([[50.0, 50.0]]))
    assert np.isfinite(lp).all() and lp[0] < -1e6


def test_sample_moments_and_marginal():
    rng = np.random.default_rng(4)
    g = random_gmm(rng, 3, 3)
    s = g.sample(200_000, np.random.default_rng(5))
    mean = g.weights @ g.means
    second = np.einsum("k,kij->ij", g.weights, g.covariances + np.einsum(
        "ki,kj->kij", g.means, g.means))
    cov = second - np.outer(mean, mean)
    np.testing.assert_allclose(s.mean(axis=0), mean, atol=0.02)
    np.testing.assert_allclose(np.cov(s.T), cov, atol=0.03)
    m = g.marginal([2, 0])
    np.testing.assert_allclose(m.means, g.means[:, [2, 0]])
    # The marginal density of a point equals the joint integrated numerically over dim 1.
    grid = np.linspace(-12, 12, 4001)
    pt = np.array([0.3, -0.2])
    joint = np.exp(g.logpdf(np.column_stack([np.full_like(grid, pt[1]), grid,
                                             np.full_like(grid, pt[0])])))
    assert np.exp(m.logpdf(pt)) == pytest.approx(np.trapezoid(joint, grid), rel=1e-6)
    # Same generator state -> same samples.
    np.testing.assert_array_equal(g.sample(10, np.random.default_rng(9)),
                                  g.sample(10, np.random.default_rng(9)))


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), k=st.integers(1, 8))
def test_joint_density_factorises_into_conditional_times_marginal(seed, k):
    # log p(x_o, x_i) = log p(x_o | x_i) + log p(x_i): an identity between three code paths.
    rng = np.random.default_rng(seed)
    g = random_gmm(rng, k, 5)
    in_dims = [4, 1]
    x = rng.normal(size=5)
    cond = g.condition(in_dims, x[in_dims])
    lhs = g.logpdf(x)
    rhs = cond.logpdf(x[[0, 2, 3]]) + g.marginal(in_dims).logpdf(x[in_dims])
    assert lhs == pytest.approx(rhs, abs=1e-8)


def test_batched_and_single_queries_agree_and_the_cache_is_reused():
    rng = np.random.default_rng(6)
    g = random_gmm(rng, 30, 7)
    c = g.conditioner([3, 4, 5, 6])
    assert g.conditioner((3, 4, 5, 6)) is c
    X = rng.normal(size=(40, 4))
    w, m = c.evaluate(X)
    for n in range(0, 40, 7):
        w1, m1 = c.evaluate_one(X[n])
        np.testing.assert_allclose(w1, w[n], rtol=1e-12, atol=1e-300)
        np.testing.assert_allclose(m1, m[n], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    np.testing.assert_allclose(c.regress(X), np.einsum("nk,nko->no", w, m), rtol=1e-12)


def test_batches_larger_than_one_chunk(monkeypatch):
    from blindsearch.models import mixture

    rng = np.random.default_rng(7)
    g = random_gmm(rng, 20, 7)
    X = rng.normal(size=(1000, 4))
    # Chunks of 64 queries: the chunked loop (with a ragged last chunk) must change nothing.
    monkeypatch.setattr(mixture, "_CHUNK_BYTES", 8 * 20 * 7 * 64)
    full = g.regress([3, 4, 5, 6], X)
    lp = g.logpdf(np.column_stack([X, X[:, :3]]))
    monkeypatch.undo()
    parts = np.vstack([g.regress([3, 4, 5, 6], X[i:i + 1]) for i in range(1000)])
    np.testing.assert_allclose(g.logpdf(np.column_stack([X, X[:, :3]])), lp, rtol=1e-13)
    np.testing.assert_allclose(full, parts, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("dim", [0, 4, 6])
def test_robust_when_one_dimension_is_scaled_by_1e4(dim):
    # gmr-style: rescaling one coordinate must rescale the answer exactly (equivariance).
    rng = np.random.default_rng(8)
    g = random_gmm(rng, 20, 7)
    s = np.ones(7)
    s[dim] = 1e4
    gs = GaussianMixture(g.weights, g.means * s, g.covariances * np.outer(s, s))
    in_dims = [3, 4, 5, 6]
    out = [0, 1, 2]
    X = rng.normal(size=(200, 4))
    want = g.regress(in_dims, X) * s[out]
    got = gs.regress(in_dims, X * s[in_dims])
    np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-10 * np.abs(want).max())
    Y = g.sample(100, rng)
    np.testing.assert_allclose(gs.logpdf(Y * s), g.logpdf(Y) - np.log(1e4), rtol=1e-10)
    cw, _ = gs.conditioner(in_dims).evaluate(X * s[in_dims])
    w0, _ = g.conditioner(in_dims).evaluate(X)
    np.testing.assert_allclose(cw, w0, rtol=1e-7, atol=1e-12)


def test_far_offset_inputs_keep_their_digits():
    # Component means at 1e6 with unit spread: naive L^-1 x - L^-1 mu would cancel digits.
    rng = np.random.default_rng(10)
    g = random_gmm(rng, 5, 4)
    off = np.array([1e6, -1e6, 1e6, 0.0])
    gf = GaussianMixture(g.weights, g.means + off, g.covariances)
    X = rng.normal(size=(30, 2))
    np.testing.assert_allclose(gf.regress([1, 3], X + off[[1, 3]]) - off[[0, 2]],
                               g.regress([1, 3], X), atol=1e-8)


def test_invalid_parameters_are_rejected_naming_the_component():
    eye = np.eye(3)
    bad = np.array([eye, np.diag([1.0, -1.0, 1.0])])
    with pytest.raises(ValueError, match="component 1 is not positive definite"):
        GaussianMixture([0.5, 0.5], np.zeros((2, 3)), bad)
    asym = np.array([eye, eye + np.triu(np.ones((3, 3)), 1) * 0.1])
    with pytest.raises(ValueError, match="component 1 is not symmetric"):
        GaussianMixture([0.5, 0.5], np.zeros((2, 3)), asym)
    with pytest.raises(ValueError, match="non-finite"):
        GaussianMixture([1.0], [[np.nan, 0, 0]], [eye])
    with pytest.raises(ValueError, match="means must be"):
        GaussianMixture([1.0, 0.0], np.zeros((1, 3)), [eye])
    with pytest.raises(ValueError, match="non-negative"):
        GaussianMixture([1.5, -0.5], np.zeros((2, 3)), [eye, eye])
    g = GaussianMixture([1.0], np.zeros((1, 3)), [eye])
    with pytest.raises(ValueError, match="out of range"):
        g.condition([3], [0.0])
    with pytest.raises(ValueError, match="nothing to predict"):
        g.regress([0, 1, 2], np.zeros(3))
    with pytest.raises(ValueError, match="columns"):
        g.regress([0, 1], np.zeros((4, 3)))


def test_arrays_are_read_only_so_the_cache_cannot_go_stale():
    g = GaussianMixture([1.0], np.zeros((1, 2)), [np.eye(2)])
    with pytest.raises(ValueError):
        g.means[0, 0] = 1.0
