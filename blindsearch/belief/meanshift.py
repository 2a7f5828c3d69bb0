"""Weighted mean-shift mode finding, vectorised over seeds.

Each iteration moves every seed s to the kernel-weighted mean of the particles,
``s <- sum_i w_i k(|x_i - s|) x_i / sum_i w_i k(|x_i - s|)``, with a Gaussian kernel of
standard deviation ``bandwidth`` (or sklearn's flat kernel of radius ``bandwidth``). For
speed an iteration is two matrix products and one in-place ``exp``: the scaled squared
distances ``-|s - x|^2 / (2 h^2)`` for all (S, N) pairs come from one (S, 5) x (5, N)
product of augmented coordinates ``[s, 1, |s|^2]`` and ``[-2c x, c |x|^2, c]``, and the
weighted sums and densities from one (S, N) x (N, 4) product with ``[w x, w]``. Float64
over centred coordinates: with numpy's float64 ``exp`` this is 5x faster than the same
work in float32 with broadcast additions (measured, S = 40, N = 1000). Seeds closer than
``merge_radius`` are merged before starting and the converged modes again at the end.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial.distance import cdist


def merge_points(points: np.ndarray, scores: np.ndarray, radius: float) -> np.ndarray:
    """Indices of points kept by greedy non-maximum suppression: best score first, drop
    every other point within ``radius`` of a kept one."""
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    order = np.argsort(-scores, kind="stable")
    p = points[order]
    close = cdist(p, p, "sqeuclidean") < radius * radius
    ii, jj = np.nonzero(np.triu(close, 1))  # close pairs, better point first
    if not len(ii):
        return order
    later: list[list[int]] = [[] for _ in range(len(p))]
    for a, b in zip(ii.tolist(), jj.tolist(), strict=True):
        later[a].append(b)
    dead = bytearray(len(p))
    keep = []
    for i in range(len(p)):
        if not dead[i]:
            keep.append(i)
            for j in later[i]:
                dead[j] = 1
    return order[np.asarray(keep, dtype=np.int64)]


def grid_keys(cells: np.ndarray) -> np.ndarray:
    """One int64 key per row of integer grid coordinates ``cells`` (N, 3): equal rows,
    equal keys."""
    c = cells - cells.min(axis=0)
    span = c.max(axis=0) + 1
    return (c[:, 0] * span[1] + c[:, 1]) * span[2] + c[:, 2]


_RADIX_LIMIT = 2.0 ** 16
_RADIX = np.array([2.0 ** 34, 2.0 ** 17, 1.0])


def cell_keys(cells: np.ndarray) -> np.ndarray:
    """One key per row of integer-valued grid coordinates ``cells`` (N, 3), float or int:
    equal rows, equal keys, ordered as the rows are lexicographically (so ``np.unique``
    labels them as it labels :func:`grid_keys`' keys).

    Coordinates below 2^16 in magnitude (a 2 cm grid over 1.3 km) are weighted by powers
    of 2^17 in one dot product, exact in float64 (below 2^51): a third of the calls of
    :func:`grid_keys`, which takes the rest.
    """
    c = np.asarray(cells)
    if c.dtype.kind == "f" and (len(c) == 0 or float(np.abs(c).max()) < _RADIX_LIMIT):
        return c @ _RADIX
    return grid_keys(c.astype(np.int64))


def _first_of_each(s: np.ndarray, thr: float) -> np.ndarray | None:
    """Indices (ascending) of the first row of ``s`` in each grid cell of side ``thr``
    (``np.round(s / thr)``), or None when no two rows share a cell: what
    ``np.unique(keys, return_index=True)`` and a sort give (the same stable sort of the
    same keys, the first of each run of equal keys), in fewer calls."""
    key = cell_keys(np.round(s / thr))
    order = np.argsort(key, kind="stable")
    ks = key[order]
    new = np.empty(len(ks), dtype=bool)
    new[:1] = True
    np.not_equal(ks[1:], ks[:-1], out=new[1:])
    if new.all():
        return None
    first = order[new]
    first.sort()
    return first


def kernel_moments(points: np.ndarray, weights: np.ndarray, bandwidth: float,
                   kernel: str = "gaussian") -> Callable[[np.ndarray], np.ndarray]:
    """``moments(s)`` -> (S, 4): ``sum_i w_i k(|x_i - s|) x_i`` and ``sum_i w_i k(.)`` at
    every query point ``s`` (S, 3): the mean-shift step and the (unnormalised) weighted
    kernel density, for the given particles and kernel."""
    x64 = np.asarray(points, dtype=float)
    w = np.asarray(weights, dtype=float)
    center = w @ x64 / max(w.sum(), 1e-300)
    x = x64 - center
    # c scales the squared distance: the Gaussian's exponent, or d2 itself (flat kernel).
    c = -0.5 / bandwidth ** 2 if kernel == "gaussian" else 1.0
    xa = np.empty((5, len(x)))
    xa[:3] = -2.0 * c * x.T
    xa[3] = c * np.einsum("ij,ij->i", x, x)
    xa[4] = c
    xw = np.empty((len(x), 4))
    xw[:, :3] = x * w[:, None]
    xw[:, 3] = w

    def moments(q: np.ndarray) -> np.ndarray:
        sa = np.empty((len(q), 5))
        s = sa[:, :3]
        np.subtract(q, center, out=s)
        sa[:, 3] = 1.0
        np.einsum("ij,ij->i", s, s, out=sa[:, 4])
        t = sa @ xa  # c |s - x|^2
        if kernel == "gaussian":
            np.minimum(t, 0.0, out=t)
            np.exp(t, out=t)
        else:
            np.less_equal(t, bandwidth ** 2, out=t)  # 1.0 inside the ball, 0.0 outside
        m = t @ xw
        m[:, :3] += m[:, 3:4] * center  # back to world coordinates
        return m

    return moments


def weighted_mean_shift(points: np.ndarray, weights: np.ndarray, seeds: np.ndarray,
                        bandwidth: float, *, kernel: str = "gaussian", max_iter: int = 10,
                        tol: float = 1e-2, merge_radius: float | None = None,
                        merge_seeds: bool = True) -> tuple[np.ndarray, np.ndarray]:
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
    merge_seeds : bool
        Also merge the seeds within ``merge_radius`` before climbing (default True: a
        shortcut for warm-started seeds). False climbs from every seed, as scikit-learn's
        ``MeanShift`` does; seeds that meet (with the flat kernel, seeds with the same
        neighbours land on the same point) then climb on as one.

    Returns
    -------
    modes : (K, 3) array
        Distinct modes, densest first.
    density : (K,) array
        Weighted kernel density (unnormalised: ``sum_i w_i k(.)``) at each mode.
    """
    moments = kernel_moments(points, weights, bandwidth, kernel)
    s = np.asarray(seeds, dtype=float).copy()
    merge_radius = 0.5 * bandwidth if merge_radius is None else merge_radius

    # Merge the seeds first: many seeds start in the same place once the belief is tight.
    if len(s) > 1 and merge_seeds:
        s = s[merge_points(s, moments(s)[:, 3], merge_radius)]
    active = np.ones(len(s), dtype=bool)
    thr = tol * bandwidth
    thr2 = thr * thr
    for _ in range(max_iter):
        idx = np.flatnonzero(active)
        if not len(idx):
            break
        sa = np.take(s, idx, axis=0)
        mom = moments(sa)
        den = mom[:, 3:]
        new = np.divide(mom[:, :3], den, out=sa.copy(), where=den > 0)
        d = new - sa
        shift2 = np.einsum("ij,ij->i", d, d)
        s[idx] = new
        # MeanShift stops at <= thr; the warm-started (merged-seed) variant at < thr.
        active[idx[shift2 <= thr2 if not merge_seeds else shift2 < thr2]] = False
        if not merge_seeds and len(idx) > 8:
            # Seeds that met (to within the stopping distance) follow the same path
            # from here: keep one (with a few seeds left the check costs more than it
            # saves; the final suppression merges what is left).
            first = _first_of_each(s, thr)
            if first is not None:
                s, active = s[first], active[first]
    dens = moments(s)[:, 3]
    keep = dens > 0
    s, dens = s[keep], dens[keep]
    sel = merge_points(s, dens, merge_radius)
    return s[sel], dens[sel]
