"""Where the touch says the hand can be: a proposal for drawing particles from a sensation.

The touch likelihood is nearly one-hot: a corner is felt only within ~5 mm of a corner of a
solid, an edge within ~5 mm of an edge, contact within 1 cm of a face. Uniform draws over
the workspace almost never land there (a corner region is ~1e-6 of the workspace), so a
filter that must find the hand again from a sensation draws from this proposal instead.

:class:`FeaturePool` labels a regular grid of cells around the solids by the feature felt at
each cell's centre (the argmax of :meth:`blindsearch.scene.Scene.sensation`); to draw for a
sensation ``z`` it picks a feature with probability ``0.8 z + 0.05`` (every feature keeps
some), a cell of that feature uniformly, and a point uniformly in the cell; "air" is drawn
uniformly over the workspace box. Its density ``q(x)`` is known in closed form, so the draws
can be importance-weighted to any target (the filter weights them by the likelihood and
the posterior density its motion history gives, :meth:`ParticleFilter.posterior_logdensity`).
"""

from __future__ import annotations

import functools

import numpy as np

from blindsearch.scene import Box, Scene

AIR = 3


def solids_shell(scene: Scene) -> Box | None:
    """The solids' bounding box grown by twice the contact distance and clipped to the
    workspace: where every contact sensation comes from (None when it misses the
    workspace)."""
    ws = scene.workspace
    margin = 2.0 * scene.contact_distance
    lo = np.maximum(np.min([b.lo for b in scene.boxes], axis=0) - margin, ws.lo)
    hi = np.minimum(np.max([b.hi for b in scene.boxes], axis=0) + margin, ws.hi)
    return Box.from_bounds(lo, hi) if np.all(hi > lo) else None


def _outer_and(masks: list[np.ndarray]) -> np.ndarray:
    """The 3-D grid of ``masks[0][i] & masks[1][j] & masks[2][k]``."""
    return masks[0][:, None, None] & masks[1][None, :, None] & masks[2][None, None, :]


class FeaturePool:
    """Cells around the solids labelled by the feature felt there (see the module
    docstring).

    Parameters
    ----------
    scene : Scene
    cell : float
        Cell size (m), default 0.0025 (half the features' radius).
    """

    def __init__(self, scene: Scene, cell: float = 0.0025):
        if not cell > 0:
            raise ValueError("cell must be positive")
        ws = scene.workspace
        shell = solids_shell(scene)
        self.ws_lo, self.ws_hi = ws.lo.copy(), ws.hi.copy()
        self.ws_volume = float(np.prod(ws.hi - ws.lo))
        self.cell = float(cell)
        # No solid reaches the workspace: one cell, which the labelling below rules out
        # (or marks air), so every draw is uniform over the workspace.
        lo, hi = (shell.lo, shell.hi) if shell is not None else (ws.lo, ws.lo + cell)
        self.lo = lo
        self.shape = tuple(int(s) for s in np.maximum(np.ceil((hi - lo) / cell), 1))
        axes = [lo[a] + (np.arange(self.shape[a]) + 0.5) * cell for a in range(3)]
        # Feasibility and the distance to the solids are separable over the grid's axes,
        # so they are built by broadcasting 1-D arrays (a tenth of the cost of evaluating
        # millions of centres); the sensation is evaluated only within the contact
        # distance: beyond it contact < 1/2 and air is the argmax (1 - contact > 1/2).
        feasible = _outer_and([(x >= ws.lo[a]) & (x <= ws.hi[a]) for a, x in enumerate(axes)])
        d2 = np.full(self.shape, np.inf)
        for b in scene.boxes:
            s = [b.half[a] - np.abs(x - b.center[a]) for a, x in enumerate(axes)]
            feasible &= ~_outer_and([sa > 0.0 for sa in s])
            o = [np.minimum(sa, 0.0) ** 2 for sa in s]
            np.minimum(d2, o[0][:, None, None] + o[1][None, :, None] + o[2][None, None, :],
                       out=d2)
        near = feasible & (d2 <= (1.0 + 1e-9) * scene.contact_distance ** 2)
        label = np.where(feasible, AIR, -1).astype(np.int8)  # -1: inside a solid, never drawn
        idx = np.nonzero(near)
        centres = np.stack([axes[a][idx[a]] for a in range(3)], axis=1)
        label[idx] = np.argmax(scene.sensation(centres), axis=1)
        self.label = label
        self.cells = [np.flatnonzero(label == f) for f in range(AIR)]
        self.counts = np.array([len(c) for c in self.cells], dtype=float)

    def mixture(self, sensation: np.ndarray) -> np.ndarray:
        """(4,) probabilities of drawing each feature (corner, edge, surface, air) for
        ``sensation``; features without a cell get none."""
        pi = 0.8 * np.asarray(sensation, dtype=float).reshape(4) + 0.05
        pi[:AIR][self.counts == 0] = 0.0
        return pi / pi.sum()

    def sample(self, sensation: np.ndarray, m: int, rng: np.random.Generator
               ) -> tuple[np.ndarray, np.ndarray]:
        """``m`` points (m, 3) drawn for ``sensation`` (4,) and the log of the proposal's
        density at each (1/m^3)."""
        pi = self.mixture(sensation)
        counts = rng.multinomial(m, pi)
        out = np.empty((m, 3))
        i = 0
        for f in range(AIR):
            k = int(counts[f])
            if k == 0:
                continue
            idx = self.cells[f][rng.integers(0, len(self.cells[f]), size=k)]
            ijk = np.stack(np.unravel_index(idx, self.shape), axis=1)
            out[i:i + k] = self.lo + (ijk + rng.random((k, 3))) * self.cell
            i += k
        k = int(counts[AIR])
        out[i:i + k] = self.ws_lo + rng.random((k, 3)) * (self.ws_hi - self.ws_lo)
        return out, self.log_density(out, pi)

    def log_density(self, points: np.ndarray, pi: np.ndarray) -> np.ndarray:
        """Log density (1/m^3) at ``points`` of the proposal with feature mixture ``pi``."""
        q = np.full(len(points), pi[AIR] / self.ws_volume)
        ijk = np.floor((points - self.lo) / self.cell).astype(np.int64)
        inside = np.all((ijk >= 0) & (ijk < np.array(self.shape)), axis=1)
        lab = np.full(len(points), -1, dtype=np.int64)
        lab[inside] = self.label[tuple(ijk[inside].T)]
        vol = self.cell ** 3
        for f in range(AIR):
            if self.counts[f] > 0:
                q[lab == f] += pi[f] / (self.counts[f] * vol)
        return np.log(q)


@functools.lru_cache(maxsize=8)
def feature_pool(scene: Scene, cell: float = 0.0025) -> FeaturePool:
    """The scene's :class:`FeaturePool`, built once a process (0.7 s of CPU for the default
    scene)."""
    return FeaturePool(scene, cell)
