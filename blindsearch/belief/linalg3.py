"""Closed-form 3x3 linear algebra, batched over leading axes.

``numpy.linalg`` pays a LAPACK call per matrix and a Python-level dispatch per batch; the
belief GMM needs determinants and inverses of many small 3x3 covariances at every filter
step, where the cofactor formulas are several times faster and exact enough for the
well-conditioned (regularised) covariances they are used on.
"""

from __future__ import annotations

import numpy as np


def det3(a: np.ndarray) -> np.ndarray:
    """Determinants of (..., 3, 3) matrices."""
    return (a[..., 0, 0] * (a[..., 1, 1] * a[..., 2, 2] - a[..., 1, 2] * a[..., 2, 1])
            - a[..., 0, 1] * (a[..., 1, 0] * a[..., 2, 2] - a[..., 1, 2] * a[..., 2, 0])
            + a[..., 0, 2] * (a[..., 1, 0] * a[..., 2, 1] - a[..., 1, 1] * a[..., 2, 0]))


def inv3(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverses and determinants of (..., 3, 3) matrices by the adjugate.

    Returns
    -------
    inv : ndarray (..., 3, 3)
    det : ndarray (...)
    """
    c = np.empty_like(a)
    c[..., 0, 0] = a[..., 1, 1] * a[..., 2, 2] - a[..., 1, 2] * a[..., 2, 1]
    c[..., 0, 1] = a[..., 0, 2] * a[..., 2, 1] - a[..., 0, 1] * a[..., 2, 2]
    c[..., 0, 2] = a[..., 0, 1] * a[..., 1, 2] - a[..., 0, 2] * a[..., 1, 1]
    c[..., 1, 0] = a[..., 1, 2] * a[..., 2, 0] - a[..., 1, 0] * a[..., 2, 2]
    c[..., 1, 1] = a[..., 0, 0] * a[..., 2, 2] - a[..., 0, 2] * a[..., 2, 0]
    c[..., 1, 2] = a[..., 0, 2] * a[..., 1, 0] - a[..., 0, 0] * a[..., 1, 2]
    c[..., 2, 0] = a[..., 1, 0] * a[..., 2, 1] - a[..., 1, 1] * a[..., 2, 0]
    c[..., 2, 1] = a[..., 0, 1] * a[..., 2, 0] - a[..., 0, 0] * a[..., 2, 1]
    c[..., 2, 2] = a[..., 0, 0] * a[..., 1, 1] - a[..., 0, 1] * a[..., 1, 0]
    det = a[..., 0, 0] * c[..., 0, 0] + a[..., 0, 1] * c[..., 1, 0] + a[..., 0, 2] * c[..., 2, 0]
    return c / det[..., None, None], det


def sym3_quadform(s: tuple[np.ndarray, ...], d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``d^T S^-1 d`` and ``det S`` for symmetric 3x3 matrices given by their six unique
    entries ``s = (s00, s11, s22, s01, s02, s12)``, each (P,), and vectors ``d`` (P, 3).

    The adjugate's six cofactors directly, never the (P, 3, 3) inverse: on contiguous
    (P,) entries it makes :func:`blindsearch.belief.entropy_bounds` about 2x faster at
    K = 100 to 200 components (the thousands of pairs of its lower bound) than
    :func:`inv3` plus an einsum.
    """
    s00, s11, s22, s01, s02, s12 = s
    c00 = s11 * s22 - s12 * s12
    c11 = s00 * s22 - s02 * s02
    c22 = s00 * s11 - s01 * s01
    c01 = s02 * s12 - s01 * s22
    c02 = s01 * s12 - s02 * s11
    c12 = s01 * s02 - s00 * s12
    det = s00 * c00 + s01 * c01 + s02 * c02
    d0, d1, d2 = d[:, 0], d[:, 1], d[:, 2]
    q = (c00 * d0 * d0 + c11 * d1 * d1 + c22 * d2 * d2
         + 2.0 * (c01 * d0 * d1 + c02 * d0 * d2 + c12 * d1 * d2))
    return q / det, det


def max_eigval_sym3(a: np.ndarray) -> np.ndarray:
    """Largest eigenvalue of symmetric (..., 3, 3) matrices (closed form, Smith 1961)."""
    p1 = a[..., 0, 1] ** 2 + a[..., 0, 2] ** 2 + a[..., 1, 2] ** 2
    q = (a[..., 0, 0] + a[..., 1, 1] + a[..., 2, 2]) / 3.0
    p2 = ((a[..., 0, 0] - q) ** 2 + (a[..., 1, 1] - q) ** 2 + (a[..., 2, 2] - q) ** 2
          + 2.0 * p1)
    p = np.sqrt(p2 / 6.0)
    safe = np.where(p > 0, p, 1.0)
    b = (a - q[..., None, None] * np.eye(3)) / safe[..., None, None]
    r = np.clip(det3(b) / 2.0, -1.0, 1.0)
    phi = np.arccos(r) / 3.0
    return np.where(p > 0, q + 2.0 * p * np.cos(phi), q)
