"""Entropy bounds of a Gaussian mixture (Huber et al. 2008) against references."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from blindsearch.belief import entropy_bounds


def _random_gmm(rng, k, d=3):
    w = rng.dirichlet(np.ones(k))
    mu = rng.normal(scale=0.05, size=(k, d))
    a = rng.normal(size=(k, d, d)) * 0.01
    cov = a @ np.swapaxes(a, 1, 2) + 1e-5 * np.eye(d)
    return w, mu, cov


def _mc_entropy(rng, w, mu, cov, n=100000):
    comp = rng.choice(len(w), size=n, p=w)
    x = np.empty((n, mu.shape[1]))
    for k in range(len(w)):
        m = comp == k
        x[m] = rng.multivariate_normal(mu[k], cov[k], size=m.sum())
    dens = sum(w[k] * multivariate_normal(mu[k], cov[k]).pdf(x) for k in range(len(w)))
    logp = np.log(dens)
    return -logp.mean(), logp.std() / np.sqrt(n)


@pytest.mark.parametrize("seed", range(5))
def test_bounds_bracket_monte_carlo(seed):
    rng = np.random.default_rng(seed)
    w, mu, cov = _random_gmm(rng, int(rng.integers(2, 7)))
    lo, hi = entropy_bounds(w, mu, cov)
    h, se = _mc_entropy(rng, w, mu, cov)
    assert lo - 4 * se <= h <= hi + 4 * se
    assert lo < hi


def test_exact_for_one_component():
    rng = np.random.default_rng(10)
    w, mu, cov = _random_gmm(rng, 1)
    lo, hi = entropy_bounds(w, mu, cov)
    assert np.isclose(hi, multivariate_normal(mu[0], cov[0]).entropy(), rtol=0, atol=1e-10)
    # The lower bound of one Gaussian is -log N(0; 0, 2 Sigma).
    ref = -multivariate_normal(np.zeros(3), 2 * cov[0]).logpdf(np.zeros(3))
    assert np.isclose(lo, ref, atol=1e-10)


@pytest.mark.parametrize("k", [2, 5, 17])
def test_k_identical_components_add_log_k_to_the_upper_bound(k):
    rng = np.random.default_rng(k)
    _, mu, cov = _random_gmm(rng, 1)
    lo1, hi1 = entropy_bounds(np.ones(1), mu, cov)
    lo, hi = entropy_bounds(np.full(k, 1.0 / k), np.repeat(mu, k, 0), np.repeat(cov, k, 0))
    assert np.isclose(hi - hi1, np.log(k), atol=1e-10)
    assert np.isclose(lo, lo1, atol=1e-10)  # the lower bound sees one Gaussian


def test_far_apart_components_make_the_bounds_meet():
    rng = np.random.default_rng(3)
    w, mu, cov = _random_gmm(rng, 4)
    mu = mu + np.arange(4)[:, None] * 100.0
    lo, hi = entropy_bounds(w, mu, cov)
    h, se = _mc_entropy(rng, w, mu, cov, n=40000)
    assert abs(hi - h) < 5 * se
    # Far apart, only the i = j terms of the lower bound survive:
    # H_L = -sum_i pi_i log(pi_i N(0; 0, 2 Sigma_i)).
    direct = -sum(w[i] * (np.log(w[i]) + multivariate_normal(np.zeros(3), 2 * cov[i]).logpdf(
        np.zeros(3))) for i in range(4))
    assert np.isclose(lo, direct, atol=1e-8)


def test_other_dimensions():
    rng = np.random.default_rng(4)
    w, mu, cov = _random_gmm(rng, 3, d=2)
    lo, hi = entropy_bounds(w, mu, cov)
    h, se = _mc_entropy(rng, w, mu, cov, n=40000)
    assert lo - 4 * se <= h <= hi + 4 * se
