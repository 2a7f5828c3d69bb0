"""Weighted mean-shift mode finding, vectorised over seeds.

Each iteration moves every seed s to the kernel-weighted mean of the particles,
``s <- sum_i w_i k(|x_i - s|) x_i / sum_i w_i k(|x_i - s|)``, with a Gaussian kernel of
standard deviation ``bandwidth`` (or sklearn's flat kernel of radius ``bandwidth``). For
speed it is one (S, N) float32 matrix of squared distances from a matrix product, one
``exp``, and one (S, N) x (N, 3) product per iteration, over centred coordinates (so
float32 keeps sub-micrometre resolution). Seeds closer than ``merge_radius`` are merged
before starting and the converged modes again at the end.
"""

from __future__ import annotations

import numpy as np


def merge_points(points: np.ndarray, scores: np.ndarray, radius: float) -> np.ndarray:
    """Indices of points kept by greedy non-maximum suppression: best score first, drop
    every other point within ``radius`` of a kept one."""
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    order = np.argsort(-scores, kind="stable")
    p = points[order]
    d2 = np.sum((p[:, None, :] - p[None, :, :]) ** 2, axis=-1)
    close = d2 < radius * radius
    alive = np.ones(len(p), dtype=bool)
    keep = []
    for i in range(len(p)):
        if alive[i]:
            keep.append(i)
            alive &= ~close[i]
    return order[np.asarray(keep, dtype=np.int64)]


def weighted_mean_shift(points: np.ndarray, weights: np.ndarray, seeds: np.ndarray,
                        bandwidth: float, *, kernel: str = "gaussian", max_iter: int = 10,
                        tol: float = 1e-2, merge_radius: float | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Climb from ``seeds`` to the modes of the weighted kernel density of ``points``.

    Parameters
    ----------
    points : (N, 3) array
    weights : (N,) array, non-negative
    seeds : (S, 3) array
    bandwidth : float
        Kernel scale, metres: the standard deviation of the Gaussian kernel, the radius
        of the flat one.
    kernel : {"gaussian", "flat"}
    max_iter : int
        Iteration cap (the seeds are warm-started, so few are needed).
    tol : float
        Stop when no seed moves more than ``tol * bandwidth``.
    merge_radius : float, optional
        Modes closer than this are merged (default ``bandwidth / 2``).

    Returns
    -------
    modes : (K, 3) array
        Distinct modes, densest first.
    density : (K,) array
        Weighted kernel density (unnormalised: ``sum_i w_i k(.)``) at each mode.
    """
    x64 = np.asarray(points, dtype=float)
    w = np.asarray(weights, dtype=float)
    center = w @ x64 / max(w.sum(), 1e-300)
    x = (x64 - center).astype(np.float32)
    wf = w.astype(np.float32)
    xx = np.einsum("ij,ij->i", x, x)
    s = (np.asarray(seeds, dtype=float) - center).astype(np.float32)
    merge_radius = 0.5 * bandwidth if merge_radius is None else merge_radius
    inv = np.float32(-0.5 / bandwidth ** 2)
    b2 = np.float32(bandwidth ** 2)

    def kernel_weights(s: np.ndarray) -> np.ndarray:
        d2 = np.einsum("ij,ij->i", s, s)[:, None] + xx[None, :] - 2.0 * (s @ x.T)
        if kernel == "gaussian":
            k = np.exp(np.maximum(d2, 0.0) * inv)
        else:
            k = (d2 <= b2).astype(np.float32)
        return k * wf[None, :]

    # Merge the seeds first: many seeds start in the same place once the belief is tight.
    if len(s) > 1:
        k = kernel_weights(s)
        s = s[merge_points(s, k.sum(axis=1), merge_radius)]
    active = np.ones(len(s), dtype=bool)
    thr = tol * bandwidth
    for _ in range(max_iter):
        if not active.any():
            break
        sa = s[active]
        k = kernel_weights(sa)
        den = k.sum(axis=1)
        ok = den > 0
        new = sa.copy()
        new[ok] = (k[ok] @ x) / den[ok, None]
        shift = np.sqrt(np.sum((new - sa) ** 2, axis=1))
        s[active] = new
        idx = np.flatnonzero(active)
        active[idx[shift < thr]] = False
    k = kernel_weights(s)
    dens = k.sum(axis=1).astype(float)
    keep = dens > 0
    s, dens = s[keep], dens[keep]
    sel = merge_points(s.astype(float), dens, merge_radius)
    return s[sel].astype(float) + center, dens[sel]
