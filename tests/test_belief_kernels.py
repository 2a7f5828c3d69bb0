"""Regularisation kernels: bandwidths, the Epanechnikov draw, the jitter covariance."""

from __future__ import annotations

import math

import numpy as np

from blindsearch.belief.kernels import (
    h_opt_epanechnikov,
    jitter_matrix,
    sample_epanechnikov,
    unit_ball_volume,
)


def test_unit_ball_volume():
    assert math.isclose(unit_ball_volume(2), math.pi)
    assert math.isclose(unit_ball_volume(3), 4.0 / 3.0 * math.pi)


def test_h_opt_formula():
    # A = [8 c_n^-1 (n+4) (2 sqrt(pi))^n]^(1/(n+4)), h = A N^(-1/(n+4)) (Musso et al.)
    n, big_n = 3, 1000
    a = (8.0 / (4.0 / 3.0 * math.pi) * 7.0 * (2.0 * math.sqrt(math.pi)) ** 3) ** (1 / 7)
    assert math.isclose(h_opt_epanechnikov(big_n, n), a * big_n ** (-1 / 7))


def test_epanechnikov_draws_have_the_kernel_moments():
    rng = np.random.default_rng(0)
    u = sample_epanechnikov(400000, 3, rng)
    r2 = np.sum(u * u, axis=1)
    assert r2.max() <= 1.0
    # E|u|^2 = n/(n+4) = 0.4286 (the sqrt(Beta) U^(1/n) bug gives 0.257).
    assert abs(r2.mean() - 3 / 7) < 0.002
    # Radial density of the Epanechnikov kernel in 3-D: p(r) ~ r^2 (1 - r^2) on [0, 1]:
    # P(r < 1/2) = (r^3/3 - r^5/5) / (1/3 - 1/5) at r = 1/2.
    p_half = ((0.5 ** 3) / 3 - (0.5 ** 5) / 5) / (1 / 3 - 1 / 5)
    assert abs(np.mean(np.sqrt(r2) < 0.5) - p_half) < 0.003
    assert np.allclose(np.cov(u.T), np.eye(3) / 7, atol=0.002)


def test_jitter_covariance_is_h2_s_over_n_plus_4():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(3, 3))
    s = a @ a.T * 1e-4 + 1e-5 * np.eye(3)
    h = h_opt_epanechnikov(1000, 3)
    b = jitter_matrix(s, h, cap=None)
    assert np.allclose(b, np.tril(b))  # a Cholesky factor
    eps = sample_epanechnikov(400000, 3, rng) @ b.T
    emp = np.cov(eps.T)
    expected = h * h * s / 7.0
    assert np.allclose(emp, expected, atol=0.01 * np.abs(expected).max())


def test_jitter_cap_clips_only_the_wide_axes():
    s = np.diag([0.2 ** 2, 0.001 ** 2, 0.05 ** 2])
    h = 0.9
    b = jitter_matrix(s, h, cap=0.01)
    bb = b @ b.T
    assert np.allclose(np.diag(bb), [0.01 ** 2, (h * 0.001) ** 2, 0.01 ** 2])
    # Batched form agrees with one at a time.
    batch = jitter_matrix(np.stack([s, 2 * s]), np.array([h, 0.5]), cap=0.01)
    assert np.allclose(batch[0], b)
    assert np.allclose(batch[1], jitter_matrix(2 * s, 0.5, cap=0.01))
