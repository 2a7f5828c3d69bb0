"""BeliefTracker: the particle filter, the belief GMM and its entropy, stepped together.

One call of :meth:`BeliefTracker.step` is one full belief step (predict, update,
resample/move, belief GMM warm-started from the previous step's modes, entropy bounds)
and returns a :class:`BeliefSummary`: what the policy needs (x̂, U) and what a log or a
viewer wants (the GMM, ESS, events).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from blindsearch.belief.entropy import entropy_bounds
from blindsearch.belief.filter import ParticleFilter, points_box
from blindsearch.belief.gmm import (
    DEFAULT_BANDWIDTH,
    DEFAULT_COVARIANCE_FLOOR,
    fit_belief_mixture,
)
from blindsearch.belief.linalg3 import max_eigval_sym3
from blindsearch.belief.models import HUMAN_MOTION, MotionModel
from blindsearch.scene import Box, Scene, StartRegion


@dataclass(frozen=True)
class BeliefSummary:
    """The belief at one step.

    Attributes
    ----------
    x_hat : (3,) array
        Believed position: mean of the heaviest belief component (m).
    U : float
        Uncertainty: the entropy upper bound ``H_upper`` (nats).
    H_lower, H_upper : float
        Huber et al. bounds on the belief GMM's entropy (nats).
    sigma_max : float
        Largest standard deviation of the heaviest component (m).
    n_modes : int
        Number of mode components: the first ``n_modes`` of ``weights``, ``means``,
        ``covariances``; the others hold outlying particles (see
        :func:`blindsearch.belief.fit_belief_mixture`).
    ess : float
        Effective sample size after weighting, before any resampling.
    resampled, reinit : bool
        Whether this step resampled / reinitialised on total degeneracy.
    weights, means, covariances : arrays (K,), (K, 3), (K, 3, 3)
        The belief GMM that U describes: mode components heaviest first, then outlier
        components.
    """

    x_hat: np.ndarray
    U: float
    H_lower: float
    H_upper: float
    sigma_max: float
    n_modes: int
    ess: float
    resampled: bool
    reinit: bool
    weights: np.ndarray = field(repr=False)
    means: np.ndarray = field(repr=False)
    covariances: np.ndarray = field(repr=False)


_FILTER_KEYS = ("likelihood_floor", "resample_threshold", "resampler", "kernel", "jitter_cap",
                "n_moves", "uniform_fraction", "model", "degeneracy_threshold", "redraw_pool",
                "history", "history_spacing", "move_history", "regenerate_threshold",
                "regenerate_factor", "regenerate_window", "jump_bayes_factor", "jump_window",
                "settle_steps", "settle_tol", "pool_cell")
#: The settings the grid filter takes; the others are the particle filter's own.
_GRID_KEYS = ("likelihood_floor", "uniform_fraction", "model")
FILTERS = ("particles", "grid")


class BeliefTracker:
    """Particle filter + belief GMM + entropy with warm starts.

    Parameters
    ----------
    scene : Scene
    n_particles : int
        Default 1000.
    rng : numpy.random.Generator or int
    init : Box, StartRegion or (M, 3) array, optional
        Initial belief (default: uniform over the feasible workspace).
    motion : MotionModel
        Gives the motion noise when ``step`` is called without ``noise_std``
        (default :data:`blindsearch.belief.models.HUMAN_MOTION`).
    dt : float
        Seconds per step, for the motion model's diffusion term (default 0.01).
    bandwidth : float
        Mean-shift bandwidth (m), default 0.03.
    covariance_floor : float
        Smallest component standard deviation (m), default 0.002.
    n_em_iter, n_seeds : int
        Belief-GMM settings (see :func:`fit_belief_mixture`; ``n_em_iter`` None: the
        kernel's default).
    gmm : dict, optional
        Further :func:`fit_belief_mixture` settings, e.g. ``{"kernel": "gaussian"}`` for
        the Gaussian-kernel summary (the default, ``"flat"``, is the one that agrees with
        scikit-learn's MeanShift + GaussianMixture).
    filter : str
        ``"particles"`` (default): the :class:`ParticleFilter`; ``"grid"``: the exact
        :class:`blindsearch.belief.grid.GridFilter` (``n_particles`` is then unused; an
        initial belief given as points becomes their bounding box; the summary is fitted to
        4000 representative cells). The grid is exact and ~20x slower a step (~0.1 s):
        a reference, not the loop's filter.
    cell : float
        The grid filter's cell size (m), default 0.005.
    summary_hold : int
        At most this many consecutive steps may *hold* the belief GMM instead of refitting
        it (default 0: refit every step, the exact summary). A held step moves the last
        fit's components by the step's displacement (as the particles moved) and keeps
        their weights, covariances and U; it is taken only while the particle set has not
        changed materially since that fit: the filter neither resampled, reinitialised
        nor regenerated, the felt feature (the sensation's largest entry) is the same, and
        the particle weights are within ``hold_tv`` of the fit's in total variation. The
        refit (mean-shift + EM + entropy) is 55-75 % of a closed-loop period; the robot's
        tracker (:func:`blindsearch.control.loop.make_tracker`) holds up to 4 steps
        (docs/belief.md, "Holding the summary", has what it changes).
    hold_tv : float
        The total-variation distance between the current weights and the last fit's above
        which a step refits (default 0.02: 2 % of the mass has moved between particles).
    **filter_params
        Passed to :class:`ParticleFilter` (``likelihood_floor``, ``resample_threshold``,
        ``resampler``, ``kernel``, ``jitter_cap``, ``n_moves``, ``uniform_fraction``,
        ``model``, ``history``, ``regenerate_threshold``, ...); the grid filter takes
        ``likelihood_floor``, ``uniform_fraction`` and ``model`` and ignores the others.
    """

    def __init__(self, scene: Scene, n_particles: int = 1000,
                 rng: np.random.Generator | int | None = None, *,
                 init: Box | StartRegion | np.ndarray | None = None,
                 motion: MotionModel = HUMAN_MOTION, dt: float = 0.01,
                 bandwidth: float = DEFAULT_BANDWIDTH,
                 covariance_floor: float = DEFAULT_COVARIANCE_FLOOR,
                 n_em_iter: int | None = None, n_seeds: int = 32, gmm: dict[str, Any] | None = None,
                 filter: str = "particles", cell: float = 0.005, summary_hold: int = 0,
                 hold_tv: float = 0.02, **filter_params: Any):
        unknown = set(filter_params) - set(_FILTER_KEYS)
        if unknown:
            raise TypeError(f"unknown BeliefTracker parameters: {sorted(unknown)}")
        if filter not in FILTERS:
            raise ValueError(f"unknown filter {filter!r} (known: {', '.join(FILTERS)})")
        self.filter_kind = filter
        self.scene = scene
        self.motion = motion
        self.dt = float(dt)
        self.bandwidth = float(bandwidth)
        self.covariance_floor = float(covariance_floor)
        self.n_em_iter = None if n_em_iter is None else int(n_em_iter)
        self.n_seeds = int(n_seeds)
        self.gmm = dict(gmm or {})
        if int(summary_hold) < 0 or not (np.isfinite(hold_tv) and hold_tv >= 0):
            raise ValueError(f"summary_hold must be >= 0 and hold_tv finite and >= 0, got "
                             f"{summary_hold}, {hold_tv}")
        self.summary_hold = int(summary_hold)
        self.hold_tv = float(hold_tv)
        self.n_held = 0  # steps that held the summary, over the tracker's life
        self._held = 0  # consecutive held steps since the last fit
        self._fit_w: np.ndarray | None = None  # the weights and felt feature of the last fit
        self._fit_feature = -1
        if filter == "grid":
            from blindsearch.belief.grid import GridFilter

            if init is not None and not isinstance(init, Box | StartRegion):
                init = points_box(init)
            self.filter: Any = GridFilter(
                scene, cell, init=init,
                **{k: v for k, v in filter_params.items() if k in _GRID_KEYS})
        else:
            self.filter = ParticleFilter(scene, n_particles, rng, init=init, **filter_params)
        self._summary: BeliefSummary | None = None
        self._summary = self._summarise()

    # ------------------------------------------------------------------ access
    @property
    def particles(self) -> np.ndarray:
        return self.filter.particles

    @property
    def weights(self) -> np.ndarray:
        return self.filter.weights

    @property
    def rng(self) -> np.random.Generator:
        return self.filter.rng

    def summary(self) -> BeliefSummary:
        """The current belief summary, without stepping."""
        assert self._summary is not None
        return self._summary

    def reset(self, init: Box | StartRegion | np.ndarray | None = None) -> BeliefSummary:
        """Start again from ``init``; returns the new summary."""
        self.filter.reset(init)
        self._summary = self._fit_w = None
        self._held = 0
        self._summary = self._summarise()
        return self._summary

    # ------------------------------------------------------------------ stepping
    def step(self, displacement: Any, sensation: Any, noise_std: float | None = None,
             bound: Any = None) -> BeliefSummary:
        """One full belief step: predict by ``displacement`` (3,), update with ``sensation``
        (4,), refit the belief GMM (or hold it: ``summary_hold``), compute the entropy
        bounds.

        ``noise_std`` (m per step) defaults to the motion model's value for this
        displacement and ``dt``. ``bound`` (3,) of -1 / 0 / +1: the workspace walls the arm
        is held against (:meth:`ParticleFilter.update`); None or zeros: none.
        """
        d = np.asarray(displacement, dtype=float).reshape(3)
        if noise_std is None:
            noise_std = self.motion.noise_std(d, self.dt)
        self.filter.predict(d, noise_std)
        self.filter.update(sensation, bound)
        if bound is not None and np.any(np.asarray(bound) != 0):
            self._fit_w = None  # a wall observation is a material change: refit
        feature = int(np.argmax(np.asarray(sensation, dtype=float)))
        if self._can_hold(feature):
            self._summary = self._hold(d)
        else:
            self._summary = self._summarise(d)
            self._fit_w = None if self.summary_hold == 0 else self.filter.weights.copy()
            self._fit_feature = feature
            self._held = 0
        return self._summary

    def _can_hold(self, feature: int) -> bool:
        """Whether this step may hold the last fit (see ``summary_hold``)."""
        pf = self.filter
        if (self._fit_w is None or self._held >= self.summary_hold
                or feature != self._fit_feature or pf.resampled or pf.reinit
                or getattr(pf, "regenerated", False)):
            return False
        w = pf.weights
        return len(w) == len(self._fit_w) and 0.5 * float(np.abs(w - self._fit_w).sum()) \
            <= self.hold_tv

    def _hold(self, displacement: np.ndarray) -> BeliefSummary:
        """The last summary moved by ``displacement``, as the particles were."""
        s = self._summary
        assert s is not None
        self._held += 1
        self.n_held += 1
        mu = s.means + displacement
        k = s.n_modes
        w = s.weights[:k]
        self.filter.set_clusters(w / w.sum(), mu[:k], s.covariances[:k])
        return BeliefSummary(
            x_hat=mu[0].copy(), U=s.U, H_lower=s.H_lower, H_upper=s.H_upper,
            sigma_max=s.sigma_max, n_modes=k, ess=float(self.filter.ess_observed),
            resampled=False, reinit=False, weights=s.weights, means=mu,
            covariances=s.covariances)

    def _summarise(self, displacement: np.ndarray | None = None) -> BeliefSummary:
        pf = self.filter
        prev = prev_cov = None
        if self._summary is not None:
            # Warm start from the last step's mode components, moved as the particles were.
            k = self._summary.n_modes
            prev, prev_cov = self._summary.means[:k], self._summary.covariances[:k]
            if displacement is not None:
                prev = prev + displacement
        params = {"n_seeds": self.n_seeds, "n_em_iter": self.n_em_iter,
                  "covariance_floor": self.covariance_floor, **self.gmm}
        g = fit_belief_mixture(pf.particles, pf.weights, self.bandwidth, init_modes=prev,
                               init_covariances=prev_cov, **params)
        # The filter localises its jitter on the mode components only: each particle,
        # outliers included, is labelled to a mode and jittered with the spread of the
        # particles so labelled. The outliers' widening of that spread is what lets the
        # uniform re-draws that explain a touch spread along the surface and rescue a
        # wrong belief (docs/belief.md, "Outlier mass, U and recovery").
        pf.set_clusters(*g.modes())
        w, mu, cov = g.weights, g.means, g.covariances
        lo, hi = entropy_bounds(w, mu, cov)
        sigma = float(np.sqrt(max(float(max_eigval_sym3(cov[0])), 0.0)))
        return BeliefSummary(
            x_hat=mu[0].copy(), U=hi, H_lower=lo, H_upper=hi, sigma_max=sigma,
            n_modes=g.n_modes, ess=float(pf.ess_observed), resampled=bool(pf.resampled),
            reinit=bool(pf.reinit), weights=w, means=mu, covariances=cov)
