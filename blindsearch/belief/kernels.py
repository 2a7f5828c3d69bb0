"""Regularisation kernels of the regularised particle filter (Musso, Oudjane & Le Gland 2001).

After resampling, each particle is jittered by ``eps = h B u`` with ``u`` drawn from a
unit kernel, ``h`` the kernel's optimal bandwidth for a Gaussian target, and ``B`` a
square root (the Cholesky factor) of the pre-resampling weighted covariance ``S``, so the
jitter has covariance ``h^2 S Var(u)``: ``h^2 S / (n + 4)`` for the Epanechnikov kernel,
``h^2 S`` for the Gaussian one.

Epanechnikov (the optimal kernel): ``A = [8 c_n^-1 (n + 4) (2 sqrt(pi))^n]^(1/(n+4))``,
``h_opt = A N^(-1/(n+4))``, ``c_n`` the volume of the unit n-ball. A sample is a uniform
direction times a radius ``r`` with ``r^2 ~ Beta(n/2, 2)``, so that ``E|u|^2 = n/(n+4)``
(a known bug elsewhere draws ``sqrt(Beta) U^(1/n)``, which gives 0.257 instead of 0.429
in 3-D).
"""

from __future__ import annotations

import math

import numpy as np


def unit_ball_volume(n: int) -> float:
    """Volume c_n of the unit n-ball."""
    return math.pi ** (n / 2) / math.gamma(n / 2 + 1)


def h_opt_epanechnikov(n_particles: int, dim: int = 3) -> float:
    """Optimal bandwidth of the Epanechnikov kernel for a Gaussian target."""
    a = (8.0 / unit_ball_volume(dim) * (dim + 4) * (2.0 * math.sqrt(math.pi)) ** dim) ** (
        1.0 / (dim + 4))
    return a * n_particles ** (-1.0 / (dim + 4))


def h_opt_gaussian(n_particles: int, dim: int = 3) -> float:
    """Optimal bandwidth of the Gaussian kernel for a Gaussian target (Silverman)."""
    return (4.0 / (n_particles * (dim + 2))) ** (1.0 / (dim + 4))


def sample_epanechnikov(n: int, dim: int, rng: np.random.Generator) -> np.ndarray:
    """(n, dim) draws from the unit Epanechnikov kernel (support: the unit ball)."""
    g = rng.standard_normal((n, dim))
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    r = np.sqrt(rng.beta(dim / 2.0, 2.0, size=n))
    return g * r[:, None]


def sample_gaussian(n: int, dim: int, rng: np.random.Generator) -> np.ndarray:
    """(n, dim) standard normal draws."""
    return rng.standard_normal((n, dim))


KERNELS = {
    "epanechnikov": (sample_epanechnikov, h_opt_epanechnikov),
    "gaussian": (sample_gaussian, h_opt_gaussian),
}
"""name -> (unit sampler, optimal bandwidth)."""


def kernel_variance(kernel: str, dim: int = 3) -> float:
    """Per-axis variance of the unit kernel: 1/(n+4) (Epanechnikov) or 1 (Gaussian)."""
    return 1.0 / (dim + 4) if kernel == "epanechnikov" else 1.0


def jitter_matrix(cov: np.ndarray, h: float | np.ndarray, cap: float | None = None,
                  kernel: str = "epanechnikov") -> np.ndarray:
    """Lower-triangular ``B`` with ``B B^T = h^2 S`` (Cholesky), optionally capped.

    ``cov`` may be one (3, 3) covariance or a batch (K, 3, 3) with ``h`` scalar or (K,).
    The cap bounds the kernel's scale along every principal axis of ``h^2 S``: for the
    Epanechnikov kernel its support radius, for the Gaussian one its standard deviation.
    A belief spread over several distant hypotheses has a covariance of tens of
    centimetres; jittering a tight mode by that would blur it, so eigenvalues of
    ``h^2 S`` above ``cap^2`` are clipped to ``cap^2`` before the factorisation.
    """
    s = np.asarray(cov, dtype=float)
    hh = np.asarray(h, dtype=float)
    s = (hh[..., None, None] ** 2) * s
    s = 0.5 * (s + np.swapaxes(s, -1, -2))
    lam, vec = np.linalg.eigh(s)
    lam = np.maximum(lam, 1e-14)
    if cap is not None:
        lam = np.minimum(lam, cap * cap)
    s = (vec * lam[..., None, :]) @ np.swapaxes(vec, -1, -2)
    return np.linalg.cholesky(0.5 * (s + np.swapaxes(s, -1, -2)))
