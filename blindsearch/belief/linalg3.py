"""Closed-form 3x3 linear algebra, batched over leading axes.

``numpy.linalg`` pays a LAPACK call per matrix and a Python-level dispatch per batch; the
belief GMM needs determinants and inverses of many small 3x3 covariances at every filter
step, where the cofactor formulas are several times faster and exact enough for the
well-conditioned (regularised) covariances they are used on. Symmetric matrices are carried
as their six unique entries.
"""

from __future__ import annotations

import numpy as np


def det3(a: np.ndarray) -> np.ndarray:
    """Determinants of (..., 3, 3) matrices."""
    return (a[..., 0, 0] * (a[..., 1, 1] * a[..., 2, 2] - a[..., 1, 2] * a[..., 2, 1])
            - a[..., 0, 1] * (a[..., 1, 0] * a[..., 2, 2] - a[..., 1, 2] * a[..., 2, 0])
            + a[..., 0, 2] * (a[..., 1, 0] * a[..., 2, 1] - a[..., 1, 1] * a[..., 2, 0]))


# A symmetric 3x3 matrix as its six unique entries, in the order 00, 11, 22, 01, 02, 12:
# ``m[..., SYM3_IU[0], SYM3_IU[1]]`` takes them from full matrices, and SYM3_FULL[a, b] is
# the position of entry (a, b) among them. The adjugate's cofactors are
# c_i = s[A_i] s[B_i] - s[C_i] s[D_i].
SYM3_IU = (np.array([0, 1, 2, 0, 0, 1]), np.array([0, 1, 2, 1, 2, 2]))
SYM3_FULL = np.array([[0, 3, 4], [3, 1, 5], [4, 5, 2]])
_CA, _CB = np.array([1, 0, 0, 4, 3, 3]), np.array([2, 2, 1, 5, 5, 4])
_CC, _CD = np.array([5, 4, 3, 3, 4, 0]), np.array([5, 4, 3, 2, 1, 5])


def sym3_cofactors(s6: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cofactors (6, ...) and determinants (...) of symmetric 3x3 matrices given by their
    six unique entries ``s6`` (6, ...) (order 00, 11, 22, 01, 02, 12): the inverse is
    ``cofactors / det``. Whole rows at a time, so a handful of array operations for any
    number of matrices."""
    c6 = s6[_CA] * s6[_CB] - s6[_CC] * s6[_CD]
    return c6, s6[0] * c6[0] + s6[3] * c6[3] + s6[4] * c6[4]


def sym3_quadform(s: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``d^T S^-1 d`` and ``det S`` for symmetric 3x3 matrices given by their six unique
    entries ``s`` (6, P) (rows s00, s11, s22, s01, s02, s12), and vectors ``d`` (P, 3).

    The cofactors directly, never the (P, 3, 3) inverse: on contiguous rows it
    makes :func:`blindsearch.belief.entropy_bounds` about 2x faster at K = 100 to 200
    components (the thousands of pairs of its lower bound) than an inverse plus an einsum.
    """
    c, det = sym3_cofactors(np.asarray(s))
    d0, d1, d2 = d[:, 0], d[:, 1], d[:, 2]
    q = (c[0] * d0 * d0 + c[1] * d1 * d1 + c[2] * d2 * d2
         + 2.0 * (c[3] * d0 * d1 + c[4] * d0 * d2 + c[5] * d1 * d2))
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
