"""Synthetic training triples with the contract-2 columns, for tests, benchmarks and demos.

Two generators:

* :func:`synthetic_triples` -- a rough imitation of search data: the air segment
  (descending, belief anywhere above the table, high entropy) and four on-table headings
  (belief on the top surface, low entropy), directions noisy around each heading;
* :func:`clustered_triples` -- each segment drawn from a known, well-separated mixture
  (``k_per_segment`` clusters in belief position and U), so BIC has a right answer.

Both return a pandas DataFrame with every column of the triples file
(:mod:`blindsearch.belief.reconstruct`).
"""

from __future__ import annotations

import numpy as np

HEADINGS = {"+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "+y": (0.0, 1.0, 0.0),
            "-y": (0.0, -1.0, 0.0)}
TOP_Z = 0.025


def _frame(d: np.ndarray, b: np.ndarray, h: np.ndarray, air: np.ndarray, rng: np.random.Generator):
    import pandas as pd

    n = d.shape[0]
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    x = b + rng.normal(scale=0.005, size=b.shape)
    contact = 1.0 - air
    return pd.DataFrame({
        "episode_index": (np.arange(n) // 200).astype(np.int64),
        "frame_index": (np.arange(n) % 200).astype(np.int64),
        "t": (np.arange(n) % 200) / 30.0,
        "dx": d[:, 0], "dy": d[:, 1], "dz": d[:, 2],
        "bx": b[:, 0], "by": b[:, 1], "bz": b[:, 2],
        "U": h, "H_lower": h - 0.2, "H_upper": h,
        # sigma of an isotropic Gaussian with that entropy: H = 4.257 + 3 log(sigma)
        "sigma_max": np.exp((h - 1.5 * np.log(2 * np.pi * np.e)) / 3.0),
        "x": x[:, 0], "y": x[:, 1], "z": x[:, 2],
        "err": np.linalg.norm(x - b, axis=1), "ess": np.full(n, 500.0),
        "n_modes": np.ones(n, dtype=np.int64), "resampled": np.zeros(n, bool),
        "reinit": np.zeros(n, bool), "s_corner": np.zeros(n), "s_edge": np.zeros(n),
        "s_surface": contact, "s_air": air, "moving": np.ones(n, bool),
    })


def synthetic_triples(n: int, rng: np.random.Generator, air_fraction: float = 0.2):
    """``n`` triples: an air segment and four on-table headings (see the module docstring).

    Parameters
    ----------
    n : int
    rng : numpy.random.Generator
    air_fraction : float
        Share of the triples in the air.
    """
    seg = np.where(rng.random(n) < air_fraction, 4, rng.integers(0, 4, n))
    d, b = np.zeros((n, 3)), np.zeros((n, 3))
    h, air = np.zeros(n), np.zeros(n)
    heads = np.array(list(HEADINGS.values()))
    for s in range(5):
        m = seg == s
        k = int(m.sum())
        if s == 4:
            d[m] = np.array([0.3, 0.2, -1.0]) + 0.3 * rng.normal(size=(k, 3))
            b[m] = rng.uniform([-0.3, -0.4, 0.05], [0.3, 0.4, 0.2], (k, 3))
            h[m] = rng.uniform(-6.0, -1.0, k)
            air[m] = 1.0
        else:
            d[m] = heads[s] + 0.2 * rng.normal(size=(k, 3)) * [1.0, 1.0, 0.1]
            b[m] = np.column_stack([rng.uniform(-0.25, 0.25, k), rng.uniform(-0.35, 0.35, k),
                                    TOP_Z + 0.002 * rng.normal(size=k)])
            h[m] = rng.uniform(-13.0, -5.0, k)
    return _frame(d, b, h, air, rng)


def clustered_triples(k_per_segment: dict[str, int], n_per_cluster: int,
                      rng: np.random.Generator, spread: float = 0.004):
    """Triples whose segments are known, well-separated mixtures.

    Each segment (``"air"`` or ``"table+x"`` etc.) gets ``k`` clusters: cluster j sits at
    its own believed position (clusters 12 cm apart) and U level, with the segment's
    heading plus small noise. Directions stay close to the heading, so after the unit
    renormalisation each cluster is still very nearly Gaussian.

    Returns
    -------
    (DataFrame, dict)
        The triples and {segment: list of cluster centres (bx, by, bz, H)}.
    """
    parts_d, parts_b, parts_h, parts_air, centres = [], [], [], [], {}
    for si, (name, k) in enumerate(sorted(k_per_segment.items())):
        is_air = name == "air"
        head = np.array([0.2, 0.1, -1.0]) if is_air else np.array(HEADINGS[name[5:]])
        centres[name] = []
        for j in range(k):
            c = np.array([-0.2 + 0.12 * j, -0.3 + 0.15 * si,
                          0.15 if is_air else TOP_Z, -12.0 + 2.0 * j])
            centres[name].append(c)
            parts_d.append(head + rng.normal(scale=0.05, size=(n_per_cluster, 3)))
            parts_b.append(c[:3] + rng.normal(scale=spread, size=(n_per_cluster, 3)))
            parts_h.append(c[3] + rng.normal(scale=0.1, size=n_per_cluster))
            parts_air.append(np.full(n_per_cluster, 1.0 if is_air else 0.0))
    df = _frame(np.vstack(parts_d), np.vstack(parts_b), np.concatenate(parts_h),
                np.concatenate(parts_air), rng)
    perm = rng.permutation(len(df))
    return df.iloc[perm].reset_index(drop=True), centres
