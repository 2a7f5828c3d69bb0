"""Small geometry helpers: covariance ellipsoids, packed per-step arrays, decimation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def covariance_ellipsoids(covariances: np.ndarray, n_std: float = 1.0
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Half-sizes and rotations (xyzw quaternions) of the ``n_std`` ellipsoids of 3x3 covariances.

    Parameters
    ----------
    covariances : (K, 3, 3) array
    n_std : float
        How many standard deviations the half-axes span (1 = the 1-sigma ellipsoid,
        which the viewer and the paper's Figure 4 draw).

    Returns
    -------
    half_sizes : (K, 3)
        ``n_std * sqrt(eigenvalues)``, along the rotated x, y, z axes.
    quaternions : (K, 4)
        xyzw (Rerun's and scipy's convention) of the rotation whose columns are the
        eigenvectors, made proper (determinant +1).
    """
    from scipy.spatial.transform import Rotation

    cov = np.asarray(covariances, dtype=np.float64).reshape(-1, 3, 3)
    cov = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    vals, vecs = np.linalg.eigh(cov)
    # A reflection (det -1) is not a rotation: flip the last axis (its sign is arbitrary).
    det = np.linalg.det(vecs)
    vecs[:, :, 2] *= np.where(det < 0, -1.0, 1.0)[:, None]
    half = n_std * np.sqrt(np.clip(vals, 0.0, None))
    quat = Rotation.from_matrix(vecs).as_quat()
    return half, quat


@dataclass(frozen=True)
class Packed:
    """Variable-length per-step rows, flat: step ``i`` is ``data[offsets[i]:offsets[i+1]]``.

    ``frames``: the frame index of each stored step (decimation may skip steps);
    ``t``: its time in seconds; ``lengths``: rows per step.
    """

    frames: np.ndarray
    t: np.ndarray
    lengths: np.ndarray

    @property
    def offsets(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(self.lengths)]).astype(np.int64)

    def __len__(self) -> int:
        return int(len(self.frames))


@dataclass(frozen=True)
class PackedParticles(Packed):
    """Particle clouds over time: ``positions`` (M, 3), ``weights`` (M,) (normalised per step)."""

    positions: np.ndarray
    weights: np.ndarray

    def step(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        o = self.offsets
        return self.positions[o[i]:o[i + 1]], self.weights[o[i]:o[i + 1]]


@dataclass(frozen=True)
class PackedMixtures(Packed):
    """Belief GMMs over time: ``weights`` (M,), ``means`` (M, 3), ``covariances`` (M, 3, 3)."""

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray

    def step(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        o = self.offsets
        s = slice(o[i], o[i + 1])
        return self.weights[s], self.means[s], self.covariances[s]


def decimate_indices(n: int, max_count: int | None) -> np.ndarray:
    """Indices of at most ``max_count`` of ``n`` items, evenly strided (all when ``None``).

    Deterministic (no random choice): after systematic resampling the copies of one
    ancestor sit next to each other, so an even stride keeps each clump in proportion
    to its size, like systematic resampling itself.
    """
    if max_count is None or n <= max_count:
        return np.arange(n)
    if max_count <= 0:
        return np.arange(0)
    return np.floor(np.arange(max_count) * (n / max_count)).astype(np.int64)


def packed_weight_colors(weights: np.ndarray, lengths: np.ndarray, alpha: int = 255
                         ) -> np.ndarray:
    """(M, 4) uint8 viridis colours, each step's weights scaled by that step's maximum."""
    from blindsearch.viz.scene import _viridis_lut

    w = np.asarray(weights, dtype=np.float64)
    lengths = np.asarray(lengths, dtype=np.int64)
    if w.size == 0:
        return np.zeros((0, 4), dtype=np.uint8)
    offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    nonempty = lengths > 0
    top = np.zeros(len(lengths))
    top[nonempty] = np.maximum.reduceat(w, offsets[nonempty])
    per_row = np.repeat(top, lengths)
    scaled = np.divide(w, per_row, out=np.zeros_like(w), where=per_row > 0)
    out = _viridis_lut()[np.clip(scaled * 255.0, 0, 255).astype(np.intp)].copy()
    out[:, 3] = alpha
    return out
