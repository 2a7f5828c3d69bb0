"""The demonstrator's own belief: a small particle filter and a cheap summary of it.

A blind person knows where they might be, not where they are. The synthetic demonstrator
keeps that knowledge as the project's particle filter (:class:`blindsearch.belief.ParticleFilter`)
with *its own* parameters (particle count, motion noise, prior volume), which
the later reconstruction does not know, and acts on a summary of it.

Why not :class:`blindsearch.belief.BeliefTracker`'s full summary (mean-shift + EM belief
GMM + entropy bounds)? It costs ~3 to 5 ms a step even at 300 particles on this machine,
which would make the default dataset (~20,000 steps) take about a minute on two cores; the
demonstrator only needs a believed position and a confidence. ``backend="tracker"``
still runs the full tracker (x̂ = the heaviest GMM component's mean), for comparison.

The cheap summary (``backend="filter"``, the default):

* **x̂** = a mode of the weighted particles, found by Gaussian mean-shift with an adaptive
  bandwidth ``h = clip(bandwidth_scale * rms spread, bandwidth_min, bandwidth_max)``
  from the previous x̂ (moved by the odometry) and a few weight-drawn seeds; the previous
  mode is kept unless another seed climbs to a density ``switch_ratio`` times higher
  (hysteresis: people do not jump between hypotheses every step). With an adaptive
  bandwidth a uniform, unimodal cloud gives its centre, and a multimodal one (four
  edges, four corners) its heaviest mode, like the belief GMM's heaviest component.
* **confidence** = the weight within ``confidence_radius`` of x̂: how sure the
  demonstrator is to be where it believes (near 1 after a corner, low on a bare surface
  or along an edge).
* **spread** = the rms distance of the weighted particles to x̂ (metres).

**Sensor resetting** (Lenser & Veloso 2000; the "augmented MCL" of Thrun, Burgard & Fox,
*Probabilistic Robotics*, 8.3.5). A person who feels a corner while believing to be in
the middle of an edge does not conclude "I am nowhere"; they conclude "I am at the corner
nearest to where I thought I was". When the sensation is surprising (the belief gives it
a mean likelihood below ``surprise``), a fraction ``reset_fraction`` of the particles is
replaced by positions where that sensation would be felt (a pool of points sampled
around the table's corners, edges and faces, or in the air around it), drawn with
probability proportional to a broad kernel (``reset_radius``) of the current belief plus
a small floor. With 300 particles this keeps the belief from being lost after the
thin-edge and corner contacts that a small filter otherwise misses; the remaining
particles keep the history (odometry, start volume) that breaks the table's symmetry.

Two more departures from the reconstruction's filter, both "a person's" answers: the
demonstrator's filter re-draws no particles uniformly over the workspace (a person does
not suddenly consider being anywhere in the room; the re-drawn particles kept a lost
belief uniform over the air, and the hand descended beside the table for ever), and
after a total degeneracy it re-seeds near its last believed position
(:meth:`OwnBelief._reseed`) instead of uniformly. Being blocked in the air (the arm's
reach) is an observation too: :meth:`OwnBelief.at_reach_limit`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.distance import cdist

from blindsearch.belief.resampling import systematic
from blindsearch.scene import Box, Scene


@dataclass(frozen=True)
class OwnBeliefState:
    """What the demonstrator knows about itself after a step."""

    x_hat: np.ndarray
    confidence: float
    spread: float


class OwnBelief:
    """The demonstrator's belief (see the module docstring).

    Parameters
    ----------
    scene : Scene
        The map the demonstrator knows.
    init : Box
        Its prior: uniform over this volume (where it thinks it may have started).
    rng : numpy.random.Generator
        Its own randomness.
    n_particles : int
        Particle count (default 300: cheap, and coarser than the reconstruction's).
    motion_noise : float
        Motion noise of its filter, metres per step.
    backend : {"filter", "tracker"}
        Cheap summary of a :class:`~blindsearch.belief.ParticleFilter` (default) or the
        full :class:`~blindsearch.belief.BeliefTracker`.
    confidence_radius : float
        Radius (m) of the "I am here" ball that defines the confidence.
    """

    def __init__(self, scene: Scene, init: Box, rng: np.random.Generator, *,
                 n_particles: int = 300, motion_noise: float = 0.002,
                 backend: str = "filter", confidence_radius: float = 0.03,
                 bandwidth_scale: float = 0.3, bandwidth_min: float = 0.01,
                 bandwidth_max: float = 0.08, n_seeds: int = 6, n_iter: int = 5,
                 switch_ratio: float = 1.5, surprise: float = 0.05,
                 reset_fraction: float = 0.5, reset_radius: float = 0.1,
                 goal_miss_likelihood: float = 0.02,
                 filter_params: dict[str, Any] | None = None):
        from blindsearch.belief import BeliefTracker, ParticleFilter

        self.scene = scene
        self.motion_noise = float(motion_noise)
        self.backend = backend
        self.confidence_radius = float(confidence_radius)
        self.bandwidth_scale = float(bandwidth_scale)
        self.bandwidth_min = float(bandwidth_min)
        self.bandwidth_max = float(bandwidth_max)
        self.n_seeds = int(n_seeds)
        self.n_iter = int(n_iter)
        self.switch_ratio = float(switch_ratio)
        self.surprise = float(surprise)
        self.goal_miss_likelihood = float(goal_miss_likelihood)
        self.reset_fraction = float(reset_fraction)
        self.reset_radius = float(reset_radius)
        self._pools: dict[int, np.ndarray] | None = None
        self.n_resets = 0
        self.n_reseeds = 0
        self.n_reach_limits = 0
        self._last_feature = -1
        self.rng = rng
        # No uniform re-draws over the workspace by default: a person does not suddenly
        # consider being anywhere in the room, and the re-drawn particles would keep a
        # lost belief uniform over the air (x̂ anywhere, the hand descending forever).
        # Recovery comes from sensor resetting and from re-seeding after a total
        # degeneracy (both near the last belief) instead.
        # Nor the settled regeneration (the filters' default): this filter is a model of a
        # person's belief, which the demonstrations record; the reconstruction's inference
        # is another matter, and the evidence for the settled default (docs/belief.md) was
        # measured on demonstrations made without it.
        fp = {"uniform_fraction": 0.0, "settle_steps": 0, **dict(filter_params or {})}
        if backend == "filter":
            self._pf = ParticleFilter(scene, n_particles, rng, init=init, **fp)
            self._tracker = None
        elif backend == "tracker":
            self._tracker = BeliefTracker(scene, n_particles, rng, init=init, **fp)
            self._pf = self._tracker.filter
        else:
            raise ValueError(f"unknown belief backend {backend!r} (filter, tracker)")
        self._x_hat: np.ndarray | None = None
        self.state = self._summarise(np.zeros(3))

    @property
    def particles(self) -> np.ndarray:
        return self._pf.particles

    @property
    def weights(self) -> np.ndarray:
        return self._pf.weights

    def step(self, odometry: np.ndarray, sensation: np.ndarray, touched: bool = False
             ) -> OwnBeliefState:
        """Predict by the sensed displacement, update with the sensation (and with whether
        the goal block is felt), summarise."""
        d = np.asarray(odometry, dtype=float)
        z = np.asarray(sensation, dtype=float)
        self._pf.predict(d, self.motion_noise)
        self._sensor_reset(z)
        self._pf.update(z)
        if self._pf.reinit and self._x_hat is not None:
            self._reseed(self._x_hat + d, z)
        if self._tracker is not None:
            self._tracker._summary = self._tracker._summarise()
        if not touched:
            self._goal_not_felt()
        self.state = self._summarise(d)
        return self.state

    def update_only(self, sensation: np.ndarray) -> OwnBeliefState:
        """Weigh the prior by the first sensation (no motion yet)."""
        self._pf.update(sensation)
        if self._tracker is not None:
            self._tracker._summary = self._tracker._summarise()
        self.state = self._summarise(np.zeros(3))
        return self.state

    # ------------------------------------------------------------------ sensor resetting
    def _pool(self, feature: int) -> np.ndarray:
        """Points near the table where ``feature`` is clearly felt (built once)."""
        if self._pools is None:
            self._pools = _feature_pools(self.scene, np.random.default_rng(12345))
        return self._pools[feature]

    def _sensor_reset(self, z: np.ndarray) -> None:
        if self.reset_fraction <= 0:
            return
        # Only a change of the felt feature can surprise: an unchanged sensation was
        # already weighed in at the previous step (this also saves a likelihood pass).
        feature = int(np.argmax(z))
        changed = feature != self._last_feature
        self._last_feature = feature
        if not changed:
            return
        pf = self._pf
        x, w = pf.particles, pf.weights
        lbar = float(w @ np.exp(pf.model.loglik(x, z)))
        if lbar >= self.surprise:
            return
        pool = self._pool(int(np.argmax(z)))
        if len(pool) == 0:
            return
        n = len(w)
        m = int(round(self.reset_fraction * n))
        # Keep n - m particles (systematic resampling by weight) ...
        keep = x[systematic(w, self.rng, n - m)]
        # ... and draw m from the pool, near the current belief (64 points of it).
        new = self._draw_near(pool, x[systematic(w, self.rng, 64)], m)
        pf.reset(np.vstack([keep, new]))
        self.n_resets += 1

    def _draw_near(self, pool: np.ndarray, refs: np.ndarray, size: int) -> np.ndarray:
        """``size`` points of ``pool`` drawn with probability proportional to a Gaussian
        kernel of radius ``reset_radius`` around the points ``refs`` (summed), plus a small
        floor so that a belief far from every pool point still draws something."""
        d2 = cdist(pool, refs, "sqeuclidean")
        pw = np.exp(-0.5 * d2 / self.reset_radius ** 2).sum(axis=1)
        pw = pw + 1e-3 * pw.max() + 1e-300
        pw /= pw.sum()
        return pool[self.rng.choice(len(pool), size=size, p=pw)]

    def _reseed(self, ref: np.ndarray, z: np.ndarray) -> None:
        """After a total degeneracy, start again near where the demonstrator thought it was.

        The filter's own answer to "nobody explains this sensation" is a uniform belief
        over the workspace: right for a robot that knows nothing, wrong for a person who
        just pushed the hand 5 cm down into where the table should be and felt nothing.
        They conclude "I am somewhere near there, where this is felt" (beside the table,
        below its top). Every particle is redrawn from the pool of the felt feature,
        with probability proportional to a kernel of radius ``reset_radius`` around
        ``ref`` (the last x̂ moved by the odometry) plus a small floor.
        """
        pool = self._pool(int(np.argmax(z)))
        if len(pool) == 0:
            return
        self._pf.reset(self._draw_near(pool, ref[None, :], len(self._pf.weights)))
        self.n_reseeds += 1

    def at_reach_limit(self, push: np.ndarray, width: float = 0.01) -> OwnBeliefState:
        """Take in "the hand cannot go further along ``push``": it is at the workspace's
        boundary (the arm's reach) on the side(s) ``push`` points to.

        Every particle's coordinate along a pushed axis is moved to within ``width`` of
        that boundary (the other coordinates are kept: the person knows how far they
        reach, not where they are along the limit); particles that land inside a solid
        are replaced by copies of the feasible ones. Weights become equal (the
        observation is decisive). Then summarised again. (Re-weighing the particles by
        their distance to the boundary would do nothing when, as is typical when the
        hand is lost, none is near it.)
        """
        pf = self._pf
        x = pf.particles.copy()
        u = np.asarray(push, dtype=float)
        lo, hi = self.scene.workspace.lo, self.scene.workspace.hi
        n_u = float(np.linalg.norm(u))
        moved = False
        for a in range(3):
            if u[a] < -0.3 * n_u:
                x[:, a] = lo[a] + self.rng.uniform(0.0, width, len(x))
                moved = True
            elif u[a] > 0.3 * n_u:
                x[:, a] = hi[a] - self.rng.uniform(0.0, width, len(x))
                moved = True
        ok = self.scene.feasible(x)
        if not moved or not ok.any():
            return self.state
        if not ok.all():
            x[~ok] = x[ok][self.rng.integers(0, int(ok.sum()), int((~ok).sum()))]
        pf.reset(x)
        self.n_reach_limits += 1
        self.state = self._summarise(np.zeros(3))
        return self.state

    def _goal_not_felt(self) -> None:
        """Weigh by "the goal block is not felt": positions touching it lose their weight.

        The touch model (:class:`blindsearch.belief.TouchModel`) does not model the goal;
        a searcher who does not feel the block knows it is not touching it. Applied only
        when that mass is noticeable (near the goal), as an importance resampling
        (systematic) with likelihood ``goal_miss_likelihood`` at touching positions and 1
        elsewhere.
        """
        pf = self._pf
        x, w = pf.particles, pf.weights
        if self._x_hat is not None and np.linalg.norm(self._x_hat - self.scene.goal_center) > 0.15:
            return  # far from the goal by belief: no mass can be touching it
        touch = self.scene.goal_touched(x)
        if float(w[touch].sum()) < 0.01:
            return
        w2 = np.where(touch, w * self.goal_miss_likelihood, w)
        c = np.cumsum(w2)
        n = len(w2)
        u = (self.rng.random() + np.arange(n)) / n
        idx = np.minimum(np.searchsorted(c, u * c[-1]), n - 1)
        pf.reset(x[idx].copy())

    # ------------------------------------------------------------------ summary
    def _summarise(self, d: np.ndarray) -> OwnBeliefState:
        x = self._pf.particles
        w = self._pf.weights
        if self._tracker is not None:
            x_hat = np.asarray(self._tracker.summary().x_hat, dtype=float)
        else:
            x_hat = self._mode(x, w, d)
        self._x_hat = x_hat
        r2 = np.sum((x - x_hat) ** 2, axis=1)
        conf = float(w[r2 <= self.confidence_radius ** 2].sum())
        spread = float(np.sqrt(w @ r2))
        return OwnBeliefState(x_hat.copy(), conf, spread)

    def _mode(self, x: np.ndarray, w: np.ndarray, d: np.ndarray) -> np.ndarray:
        mean = w @ x
        rms = float(np.sqrt(w @ np.sum((x - mean) ** 2, axis=1) / 3.0))
        h = float(np.clip(self.bandwidth_scale * rms, self.bandwidth_min, self.bandwidth_max))
        # Seeds: the previous mode carried by the odometry first, then weight-drawn particles
        # (systematic draw: deterministic given the weights and one uniform).
        c = np.cumsum(w)
        u = (self.rng.random() + np.arange(self.n_seeds)) / self.n_seeds
        idx = np.minimum(np.searchsorted(c, u * c[-1]), len(w) - 1)
        seeds = x[idx]
        if self._x_hat is not None:
            seeds = np.vstack([self._x_hat + d, seeds])
        inv = -0.5 / (h * h)
        xx = np.sum(x * x, 1)[None]
        xt = x.T
        for _ in range(self.n_iter):
            d2 = np.sum(seeds * seeds, 1)[:, None] - 2.0 * seeds @ xt + xx
            k = np.exp(np.maximum(d2, 0.0) * inv) * w[None]
            s = k.sum(1)
            ok = s > 1e-300
            seeds = np.where(ok[:, None], (k @ x) / np.where(ok, s, 1.0)[:, None], seeds)
        d2 = np.sum(seeds * seeds, 1)[:, None] - 2.0 * seeds @ xt + xx
        dens = (np.exp(np.maximum(d2, 0.0) * inv) * w[None]).sum(1)
        best = int(np.argmax(dens))
        if self._x_hat is not None and dens[0] * self.switch_ratio >= dens[best]:
            best = 0
        return seeds[best]


def _feature_pools(scene: Scene, rng: np.random.Generator, per: int = 300,
                   margin: float = 0.012) -> dict[int, np.ndarray]:
    """Points around the table's corners, edges and faces (and the air near it), grouped
    by the feature clearly felt there (sensation entry > 0.9), feasible only."""
    from blindsearch.scene import AIR

    t = scene.table
    cand = []
    for c in t.corners():
        cand.append(c + rng.uniform(-margin, margin, (per, 3)))
    for a, b in t.edges():
        u = rng.random((per, 1))
        cand.append(a + u * (b - a) + rng.uniform(-margin, margin, (per, 3)))
    lo, hi = t.lo, t.hi
    for axis in range(3):
        for face, sgn in ((lo[axis], -1.0), (hi[axis], 1.0)):
            p = lo + rng.random((2 * per, 3)) * (hi - lo)
            p[:, axis] = face + sgn * rng.uniform(0.0, scene.contact_distance, 2 * per)
            cand.append(p)
    air_lo, air_hi = lo - 0.06, hi + 0.06
    cand.append(air_lo + rng.random((4 * per, 3)) * (air_hi - air_lo))
    pts = np.vstack(cand)
    pts = pts[scene.feasible(pts)]
    sens = scene.sensation(pts)
    best = np.argmax(sens, axis=1)
    clear = sens[np.arange(len(pts)), best] > 0.9
    pools = {k: pts[clear & (best == k)] for k in range(4)}
    pools[AIR] = pools[AIR]
    return pools
