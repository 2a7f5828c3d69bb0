"""An exact grid (point-mass) Bayes filter over the hand position: the reference the
particle filter is checked against, and a filter a user can select (``--filter grid``).

The belief is a probability per cell of a regular grid over a box (default: the scene's
workspace), with the same models as the particle filter (:mod:`blindsearch.belief.models`):

* **predict**: the mass moves by the displacement and is blurred by ``N(0, sigma^2 I)``,
  then mixed with the uniform density over the feasible cells,
  ``(1 - eps) K + eps U`` (the particle filter's transition kernel). A displacement is
  applied in whole cells and its remainder carried to the next step (the mass is never
  interpolated, which would add a numerical diffusion of up to a quarter cell squared per
  step, larger than a robot's motion noise); the noise variance is accumulated per axis and
  applied as one Gaussian blur once it reaches a quarter of a cell squared. The belief's
  positions are the cell centres plus the carried remainder (``offset``), so a position
  is exact to half a cell.
* **update**: every cell is weighted by ``max(1 - JSD(z || M_v(c)), floor)`` at its centre
  ``c`` (0 at infeasible centres). The virtual sensations are computed once; cells whose
  sensation is pure air (everything farther than the contact distance from the solids,
  most of the workspace) share one value, so a step costs a likelihood evaluation over the
  shell of cells near the solids only.

With ``eps > 0`` the exact posterior never vanishes (the floor keeps every feasible
cell's likelihood positive); with ``eps = 0`` it can, and the belief then restarts from the
uniform one weighted by the observation (counted in ``n_reinit``).

Cost: the default scene's workspace at 5 mm cells is 3.0 M cells, about 25-60 ms a filter
step on one core, ~0.1 s with the belief summary (fitted to 4000 representative cells,
:meth:`GridFilter.representative`), against ~2 ms and ~5 ms for the particle filter: exact,
but slower than the robot's 50 Hz loop, and a 150-demonstration reconstruction takes
hours. It is the oracle of ``tests/test_belief_oracle.py``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.ndimage import gaussian_filter1d

from blindsearch.belief.models import WALL_TOLERANCE, TouchModel, walls
from blindsearch.scene import Box, Scene, StartRegion

#: A cell's sensation is "pure air" when its air entry is at least this.
_AIR = 1.0 - 1e-9


class GridFilter:
    """Point-mass Bayes filter on a regular grid (see the module docstring).

    Parameters
    ----------
    scene : Scene
        The map.
    cell : float or (3,) floats
        Cell size along x, y, z (m), default 0.005.
    box : Box, optional
        The region gridded (default: the scene's workspace); mass that leaves it is lost
        (as a particle leaving the workspace is infeasible).
    init : Box, StartRegion or None
        Initial belief: uniform over the feasible cells (default) or over those inside
        the box.
    model : TouchModel, optional
        Default ``TouchModel(scene, floor=likelihood_floor)``.
    likelihood_floor : float
        Default 1e-3 (the particle filter's).
    uniform_fraction : float
        ``eps`` of the transition kernel (default 0.01, the particle filter's).
    """

    def __init__(self, scene: Scene, cell: float | tuple[float, float, float] = 0.005, *,
                 box: Box | None = None, init: Box | StartRegion | None = None,
                 model: TouchModel | None = None, likelihood_floor: float = 1e-3,
                 uniform_fraction: float = 0.01):
        self.scene = scene
        self.cell = np.broadcast_to(np.asarray(cell, dtype=float), (3,)).copy()
        if not np.all(self.cell > 0) or not np.all(np.isfinite(self.cell)):
            raise ValueError("cell sizes must be positive")
        self.box = box if box is not None else scene.workspace
        if not 0.0 <= uniform_fraction < 1.0:
            raise ValueError("uniform_fraction must be in [0, 1)")
        self.uniform_fraction = float(uniform_fraction)
        self.bound_tolerance = WALL_TOLERANCE
        self.model = model if model is not None else TouchModel(scene, floor=likelihood_floor)
        shape = np.maximum(np.floor((self.box.hi - self.box.lo) / self.cell + 1e-9), 1)
        self.shape = tuple(int(s) for s in shape)
        n_cells = int(np.prod(self.shape))
        if n_cells > 50_000_000:
            raise ValueError(f"{n_cells} cells: use larger cells or a smaller box")
        self.axes = [self.box.lo[a] + (np.arange(self.shape[a]) + 0.5) * self.cell[a]
                     for a in range(3)]
        centres = self.centres()
        feasible = scene.feasible(centres).reshape(self.shape)
        if not feasible.any():
            raise ValueError("no feasible cell in the box")
        self._feasible = feasible
        self._uniform = feasible / feasible.sum()
        # The virtual sensations, computed once. Pure-air cells share one likelihood.
        mv = scene.sensation(centres)
        near = (mv[:, 3] < _AIR) & feasible.reshape(-1)
        self._near = np.flatnonzero(near)
        self._mv_near = mv[near]
        self._air = np.array([0.0, 0.0, 0.0, 1.0])
        self.reset(init)

    # ------------------------------------------------------------------ state
    def centres(self) -> np.ndarray:
        """(n_cells, 3) cell centres, C order (the grid's own frame, without ``offset``)."""
        g = np.meshgrid(*self.axes, indexing="ij")
        return np.stack(g, axis=-1).reshape(-1, 3)

    def reset(self, init: Box | StartRegion | None = None) -> None:
        """Start again from ``init`` (uniform over the feasible cells, or over those inside
        the box)."""
        if isinstance(init, StartRegion):
            init = init.box
        if init is None:
            p = self._uniform.copy()
        elif isinstance(init, Box):
            c = self.centres().reshape(*self.shape, 3)
            inside = np.all((c >= init.lo) & (c <= init.hi), axis=-1) & self._feasible
            if not inside.any():
                raise ValueError("the initial box holds no feasible cell")
            p = inside / inside.sum()
        else:
            raise TypeError("GridFilter init must be None, a Box or a StartRegion")
        self._p = p.astype(float)
        self._support: tuple[np.ndarray, np.ndarray] | None = None
        self.offset = np.zeros(3)
        self._var = np.zeros(3)
        self.n_steps = 0
        self.n_reinit = 0
        self.reinit = False
        self.resampled = False

    @property
    def probabilities(self) -> np.ndarray:
        """The belief, one probability per cell (``shape``), summing to 1. A view."""
        return self._p

    def support(self) -> tuple[np.ndarray, np.ndarray]:
        """Every cell with mass: positions (M, 3) (centres plus ``offset``) and weights
        (M,), unsorted (what the moments use; a belief summary takes
        :meth:`representative`)."""
        flat = self._p.reshape(-1)
        idx = np.flatnonzero(flat > 0)
        w = flat[idx] / flat[idx].sum()
        ii = np.unravel_index(idx, self.shape)
        pts = np.stack([self.axes[a][ii[a]] for a in range(3)], axis=1) + self.offset
        return pts, w

    # What BeliefTracker reads from a filter: the belief as weighted points, and flags.
    #: How many representative cells a belief summary is fitted to.
    summary_points = 4000

    @property
    def particles(self) -> np.ndarray:
        """:meth:`representative` cells' positions (``summary_points`` of them at most)."""
        return self._summary_support()[0]

    @property
    def weights(self) -> np.ndarray:
        """:meth:`representative` cells' weights."""
        return self._summary_support()[1]

    @property
    def ess_observed(self) -> float:
        """1 / sum p^2 over the cells: the number of equally likely cells it amounts to."""
        return float(1.0 / np.sum(self._p * self._p))

    def set_clusters(self, *args: Any) -> None:
        """Nothing to localise: the grid has no jitter (BeliefTracker calls it)."""

    def _summary_support(self) -> tuple[np.ndarray, np.ndarray]:
        # Computed once per belief: BeliefTracker reads particles and weights in turn.
        if self._support is None:
            self._support = self.representative(self.summary_points)
        return self._support

    def representative(self, m: int = 4000) -> tuple[np.ndarray, np.ndarray]:
        """At most ``m`` cells standing for the whole belief: a systematic resample of the
        cells in proportion to their mass (deterministic, the midpoints of ``m`` equal
        slices of the cumulative mass), duplicates merged. Their positions (centres plus
        ``offset``) and weights (copies / m). What the belief summary is fitted to: the
        heaviest cells of a broad belief are an arbitrary subset of near-equal ones."""
        c = np.cumsum(self._p.reshape(-1))
        u = (np.arange(m) + 0.5) / m * c[-1]
        idx, counts = np.unique(np.minimum(np.searchsorted(c, u), len(c) - 1),
                                return_counts=True)
        ii = np.unravel_index(idx, self.shape)
        pts = np.stack([self.axes[a][ii[a]] for a in range(3)], axis=1) + self.offset
        return pts, counts / counts.sum()

    def _marginals(self) -> list[np.ndarray]:
        return [self._p.sum(axis=tuple(b for b in range(3) if b != a)) for a in range(3)]

    def mean(self) -> np.ndarray:
        """Posterior mean (m)."""
        return np.array([m @ ax for m, ax in zip(self._marginals(), self.axes, strict=True)]
                        ) + self.offset

    def covariance(self) -> np.ndarray:
        """Posterior covariance (m^2)."""
        pts, w = self.support()
        d = pts - w @ pts
        return (d * w[:, None]).T @ d

    def mass_within(self, point: Any, radius: float) -> float:
        """The belief's mass within ``radius`` (m) of ``point``."""
        pts, w = self.support()
        return float(w[np.linalg.norm(pts - np.asarray(point, float), axis=1) < radius].sum())

    def mode(self) -> np.ndarray:
        """The centre (plus offset) of the most probable cell."""
        i = np.unravel_index(int(np.argmax(self._p)), self.shape)
        return np.array([self.axes[a][i[a]] for a in range(3)]) + self.offset

    # ------------------------------------------------------------------ steps
    def predict(self, displacement: Any, noise_std: float) -> None:
        """Move the mass by ``displacement`` (3,) with N(0, noise_std^2 I) noise, then mix
        in ``uniform_fraction`` of the uniform belief."""
        d = np.asarray(displacement, dtype=float).reshape(3)
        if not np.all(np.isfinite(d)):
            raise ValueError("displacement must be finite")
        self.offset = self.offset + d
        k = np.rint(self.offset / self.cell).astype(int)
        if np.any(k != 0):
            self._p = _shift(self._p, k)
            self.offset = self.offset - k * self.cell
        self._var = self._var + float(noise_std) ** 2
        for a in range(3):
            if self._var[a] >= 0.25 * self.cell[a] ** 2:
                self._p = gaussian_filter1d(self._p, np.sqrt(self._var[a]) / self.cell[a],
                                            axis=a, mode="constant", cval=0.0, truncate=4.0)
                self._var[a] = 0.0
        self._p *= self._feasible
        total = self._p.sum()
        eps = self.uniform_fraction
        if total > 0:
            self._p = (1.0 - eps) * self._p / total + eps * self._uniform
        else:
            self._p = self._uniform.copy()
        self._support = None

    def likelihood(self, sensation: Any) -> np.ndarray:
        """(shape) likelihood of ``sensation`` (4,) at every cell centre (0 infeasible)."""
        z = np.asarray(sensation, dtype=float).reshape(4)
        air = float(np.exp(self.model.loglik_between(z, self._air)))
        lik = np.where(self._feasible, air, 0.0).reshape(-1)
        lik[self._near] = np.exp(self.model.loglik_between(z, self._mv_near))
        return lik.reshape(self.shape)

    def update(self, sensation: Any, bound: Any = None) -> None:
        """Weight every cell by the likelihood of ``sensation`` (4,) and normalise; restart
        from the uniform belief weighted by it when nothing explains it. ``bound``: the
        workspace walls the arm is held against (:meth:`ParticleFilter.update`), cells
        farther than ``bound_tolerance`` (or a cell) from one weighted by the floor."""
        z = np.asarray(sensation, dtype=float).reshape(4)
        if not np.all(np.isfinite(z)):
            raise ValueError("sensation must be finite")
        self.n_steps += 1
        lik = self.likelihood(z)
        for axis, at in walls(self.scene, bound):
            tol = max(self.bound_tolerance, float(self.cell[axis]))
            far = np.abs(self.axes[axis] + self.offset[axis] - at) > tol
            shape = [1, 1, 1]
            shape[axis] = -1
            lik = lik * np.where(far, self.model.floor, 1.0).reshape(shape)
        p = self._p * lik
        total = p.sum()
        # With eps > 0 every feasible cell keeps mass and the floor keeps every likelihood
        # positive: the exact posterior never needs a restart; with eps = 0 it can vanish.
        self.reinit = not total > 0
        if self.reinit:
            self.n_reinit += 1
            p = self._uniform * lik
            total = p.sum()
        self._p = p / total
        self._support = None

    def step(self, displacement: Any, noise_std: float, sensation: Any) -> None:
        """``predict`` then ``update``."""
        self.predict(displacement, noise_std)
        self.update(sensation)


def _shift(p: np.ndarray, k: np.ndarray) -> np.ndarray:
    """``p`` shifted by ``k`` whole cells per axis, zero filled (mass leaving is lost)."""
    out = np.zeros_like(p)
    src, dst = [], []
    for a in range(3):
        n, s = p.shape[a], int(k[a])
        if abs(s) >= n:
            return out
        src.append(slice(max(-s, 0), n - max(s, 0)))
        dst.append(slice(max(s, 0), n - max(-s, 0)))
    out[tuple(dst)] = p[tuple(src)]
    return out
