"""The regularised particle filter (regularised SIS with resample-move), the algorithm.

What is filtered (touch likelihood, feasibility) lives in :mod:`blindsearch.belief.models`;
this module only knows "a log-likelihood of the current observation at these points".

One step is :meth:`ParticleFilter.predict` then :meth:`ParticleFilter.update`:

1. **predict** moves every particle by the displacement plus N(0, sigma^2 I) noise, then
   re-draws a fixed fraction ``uniform_fraction`` (default 1 %) of the particles
   uniformly over the feasible workspace. This is the transition kernel
   ``(1 - eps) N(x + d, sigma^2 I) + eps U(workspace)``: the randomly chosen particles
   that are replaced thin the old belief without biasing it, the others are rescaled to
   total weight ``1 - eps`` and the new ones share ``eps``. It is what lets a false
   belief recover (method.md section 2). With ``redraw_pool`` (default 200) the update
   importance-samples these re-drawn particles from a pool where the observation is
   likely, carrying the same posterior mass (see the class docstring).
2. **update** adds the log-likelihood to the log-weights and normalises with
   log-sum-exp. If no particle explains the observation better than
   ``degeneracy_threshold`` (or every particle is infeasible, or those that explain it
   all had zero weight), the belief is *totally degenerate*: it is reinitialised
   uniformly over the workspace and weighted by the same observation, and ``n_reinit``
   counts it. Weights never become NaN.
3. When the observation surprises the belief (its predictive likelihood
   ``sum w p(z | x)``, or with ``regenerate_window`` K > 1 that of the last K
   observations, the product of the steps', is below ``regenerate_threshold``, default
   0.25, or nobody explains it), the particle set is **regenerated**:
   ``regenerate_factor * N`` candidates drawn where the touch says the hand can be
   (:mod:`blindsearch.belief.proposal`), weighted by the likelihood and the posterior
   density the motion history gives (:meth:`ParticleFilter.posterior_logdensity`), N
   resampled from them and moved (4.).
   On first contact a handful of particles would otherwise survive and their
   descendants become the belief, often on a mirror image the motion rules out. A
   window K > 1 catches contact that comes gradually (an arm slowing onto the table feels
   contact rise over several steps): no single step is surprising enough, yet together
   they are, and the resamplings between them keep the few particles that happened to be
   low. It is not the default: in the closed loop it made false-belief recovery worse,
   not better (docs/belief.md, "Gradual contact"). ``jump_bayes_factor`` F > 0 also
   regenerates when the weight on particles descended from uniform re-draws grows by
   odds F within ``jump_window`` steps (a false belief found by a gradual contact), from
   a proposal that includes the old particles; an option too (docs/belief.md, "The jump
   test"). ``settle_steps`` S > 0 (default 3) regenerates once after each change of the
   felt feature, when the sensation has been steady for S steps (the contact has finished
   building up), from the same proposal (docs/belief.md, "The settled regeneration").
4. When ESS = 1 / sum w^2 falls below ``resample_threshold * N`` (default N/2) the
   particles are resampled (systematic by default; any
   :mod:`blindsearch.belief.resampling` scheme or callable) and moved: ``n_moves``
   Metropolis steps (default 2) whose proposal is the regularisation jitter (Epanechnikov
   kernel at ``h_opt`` times the Cholesky factor of the pre-resampling covariance, capped
   at ``jitter_cap``) and whose target is the current likelihood. On first contact only a
   few of 1000 particles survive; plain regularisation then keeps their clumps and may
   lose the truth, the resample-move steps spread them over the consistent region
   (``shared/reference/lessons.md``). With ``n_moves=0`` the jitter is applied
   unconditionally (the textbook regularised filter).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from blindsearch.belief.em import component_logpdf, labelled_moments
from blindsearch.belief.kernels import KERNELS, jitter_matrix
from blindsearch.belief.models import WALL_TOLERANCE, TouchModel, wall_loglik, walls
from blindsearch.belief.proposal import feature_pool, solids_shell
from blindsearch.belief.resampling import Resampler, get_resampler
from blindsearch.scene import Box, Scene, StartRegion, within

_NEVER = np.iinfo(np.int64).min // 2
"""The re-draw step of a particle that was never re-drawn."""
CLOUD_SIGMA = 0.005
"""Kernel sd (m) of the old particles' share of a jump-test regeneration's proposal."""
DEFAULT_SETTLE_STEPS = 3
"""The settled regeneration's wait (steps of a steady sensation after a change of the felt
feature): the default of the particle filter and of every command that runs one (``belief``,
``rollout``, ``evaluate``, the demo; 0 turns it off). Chosen over four reconstruction draws
of each pipeline (docs/belief.md, "The settled regeneration", "Four draws of each
pipeline"): the belief back after more teleports, one model for both (209 against 187 of
220), the learned policy better from a perfect belief on the table top draw for draw, the
same from uniform starts; for 1.05-1.36x the reconstruction's time."""


def jump_factor_ok(factor: float) -> bool:
    """Whether ``factor`` is a valid ``jump_bayes_factor``: 0 (off) or above 1."""
    return factor == 0.0 or factor > 1.0


def _logsumexp(a: np.ndarray) -> float:
    m = float(np.max(a))
    if not np.isfinite(m):
        return m
    return m + float(np.log(np.sum(np.exp(a - m))))


def sample_uniform_feasible(scene: Scene, box: Box, n: int, rng: np.random.Generator,
                            max_rounds: int = 100) -> np.ndarray:
    """(n, 3) points uniform over ``box`` restricted to the scene's feasible set.

    Rejection sampling; if the box is (almost) entirely infeasible, the remaining points
    are taken from the box unconstrained rather than looping forever.
    """
    lo, hi = box.lo, box.hi
    out = np.empty((n, 3))
    filled = 0
    for _ in range(max_rounds):
        if filled >= n:
            break
        need = n - filled
        cand = lo + rng.random((int(need * 1.3) + 8, 3)) * (hi - lo)
        cand = cand[scene.feasible(cand)][:need]
        out[filled:filled + len(cand)] = cand
        filled += len(cand)
    if filled < n:
        out[filled:] = lo + rng.random((n - filled, 3)) * (hi - lo)
    return out


@functools.lru_cache(maxsize=16)
def _feasible_volume(scene: Scene, box: Box, n: int = 48) -> float:
    """Feasible volume of ``box`` (m^3), counted on an n^3 midpoint grid (no randomness).
    Cached: it costs ~27 ms, and a reconstruction builds a filter per episode."""
    g = [(np.arange(n) + 0.5) / n * (box.hi[a] - box.lo[a]) + box.lo[a] for a in range(3)]
    pts = np.stack(np.meshgrid(*g, indexing="ij"), axis=-1).reshape(-1, 3)
    return float(np.prod(box.hi - box.lo) * max(np.mean(scene.feasible(pts)), 1.0 / n ** 3))


def points_box(points: np.ndarray, margin: float = 0.005) -> Box:
    """The bounding box of ``points`` (M, 3) grown by ``margin`` (m): how an initial belief
    given as points becomes a density (the history's prior, the grid filter's start)."""
    pts = np.asarray(points, dtype=float)
    return Box.from_bounds(pts.min(axis=0) - margin, pts.max(axis=0) + margin)


def initial_particles(scene: Scene, n: int, rng: np.random.Generator,
                      init: Box | StartRegion | np.ndarray | None = None) -> np.ndarray:
    """Initial particles: uniform over the workspace (default), a Box, a StartRegion, or
    given points (N, 3) (any number M: taken as they are if M == n, else n drawn from them
    with replacement)."""
    if init is None:
        return sample_uniform_feasible(scene, scene.workspace, n, rng)
    if isinstance(init, StartRegion):
        init = init.box
    if isinstance(init, Box):
        return sample_uniform_feasible(scene, init, n, rng)
    pts = np.asarray(init, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise ValueError(f"init points must have shape (M, 3), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("init points must be finite")
    if len(pts) == n:
        return pts.copy()
    return pts[rng.integers(0, len(pts), size=n)]


class ParticleFilter:
    """Regularised particle filter over the hand position (see the module docstring).

    Parameters
    ----------
    scene : Scene
        The map.
    n_particles : int
        Number of particles N (default 1000).
    rng : numpy.random.Generator or int
        The source of every random choice (an int seeds a new Generator).
    init : Box, StartRegion or (M, 3) array, optional
        Initial belief; default uniform over the scene's feasible workspace.
    model : TouchModel, optional
        The observation model; default ``TouchModel(scene, floor=likelihood_floor)``.
    likelihood_floor : float
        Floor of ``1 - JSD`` (default 1e-3), used when ``model`` is not given.
    resample_threshold : float
        Resample when ESS < ``resample_threshold * N`` (default 0.5).
    resampler : str or callable
        ``"systematic"`` (default), ``"stratified"``, ``"residual"``, ``"multinomial"``,
        or ``fn(weights, rng, n) -> indices``.
    kernel : str
        Regularisation kernel: ``"epanechnikov"`` (default) or ``"gaussian"``.
    jitter_cap : float or None
        Largest kernel scale along any axis, metres (default 0.03); None: uncapped.
    n_moves : int
        Metropolis resample-move steps after each resampling (default 2); 0 = plain
        regularisation.
    uniform_fraction : float
        Fraction of particles re-drawn uniformly over the workspace at every predict
        (default 0.01).
    degeneracy_threshold : float
        Total degeneracy = no particle has a likelihood above this (default 0.1). Real
        sensations are not exactly one-hot, so a particle in a wrong feature rarely sits
        exactly at the floor: against a 99 %-surface reading, a particle in the air scores
        1 - JSD = 0.04.
    redraw_pool : int
        Importance-sample the uniform re-draws (default 200; 0: plain re-draws). At each
        update the ``uniform_fraction * N`` particles re-drawn at the last predict are
        replaced by as many picks from a pool (themselves, ``redraw_pool / 2`` points
        uniform over the workspace and ``redraw_pool / 2`` near the solids), in
        proportion to ``p(z | x) U(x) / q(x)``, ``q`` the pool's mixture density; they then
        carry the uniform component's posterior mass ``eps * Z``, ``Z`` the pool's
        unbiased estimate of the mean likelihood over the workspace. The filter's target
        is unchanged (the same transition kernel ``(1 - eps) N + eps U``, the same
        posterior); only that component is represented where its posterior lies. Plain
        re-draws mostly land where the observation rules them out (off the edge that is
        felt) and die, which is why a false belief re-converged so rarely with 1 % of
        N = 1000 (docs/belief.md).
    history : int
        Checkpoints of the motion history kept (default 400; 0: none, and the
        regeneration weighs by the current sensation only).
    history_spacing : float
        Travel between checkpoints (m, default 0.005); a checkpoint is also kept whenever
        the felt feature changes.
    move_history : int
        Last checkpoints the resample-move steps also score (default 0: the current
        likelihood only).
    regenerate_threshold : float
        Regenerate when the predictive likelihood of the last ``regenerate_window``
        sensations falls below it (default 0.25; 0: never, the filter as it was before the
        regeneration, bit for bit).
    regenerate_window : int
        Sensations whose joint predictive likelihood is tested (default 1: each step
        alone, the filter as it was before the option, bit for bit). The window restarts
        after each regeneration.
    regenerate_factor : int
        Candidates per particle at a regeneration (default 10).
    jump_bayes_factor : float
        Also regenerate when the last ``jump_window`` observations favour "the hand
        jumped" over "it did not" by more than this factor (default 0: off, the filter as
        it was before the option, bit for bit). The particles descended from a uniform
        re-draw carry the filter's own posterior probability that the hand jumped at some
        point; the factor is the change of its odds over the window. While the hand moves
        through the air the re-drawn particles spread over all of it (every position in
        the air explains "air"); when contact then builds up over several steps, none of
        them surprising enough for the predictive trigger, the few of them that happen to
        lie near a surface take the whole weight and become the belief (docs/belief.md,
        "The jump test"). The regeneration instead weighs candidates from everywhere the
        touch allows by the whole remembered history, jump terms included.
    jump_window : int
        Steps over which the odds change is measured (default 10: 0.2 s at 50 Hz).
    settle_steps : int
        Also regenerate once after every change of the felt feature (the argmax of the
        sensation: air, surface, edge, corner), as soon as the sensation has settled: no
        entry has changed by more than ``settle_tol`` a step over the last
        ``settle_steps`` steps (default :data:`DEFAULT_SETTLE_STEPS`, 3; 0 turns it off:
        the filter as it was before the option, bit for bit). A contact that builds up
        over several steps (an arm slowing onto the table) is surprising as a whole but at
        no single step, and the resamplings while it builds keep the few particles that
        happened to lie where it was first felt; once it has settled, the regeneration
        weighs candidates from everywhere the touch now allows by the whole remembered
        history, which holds every step of the build-up.
        Its proposal includes the old particles (as the jump test's), so a belief that was
        right is kept. At most one regeneration per feature change, and none when the
        belief was already regenerated since the change from the settled sensation (a
        contact felt in full at once surprises the belief: that regeneration is not
        repeated; docs/belief.md, "The settled regeneration").
    settle_tol : float
        The largest change of a sensation entry a step that counts as settled (default
        0.02).
    pool_cell : float
        Cell of the feature proposal the candidates are drawn from (m, default 0.0025).
    bound_tolerance : float
        With a workspace-wall observation (``update(..., bound=...)``): particles farther
        than this from the wall the arm is held against score the likelihood floor
        (default 0.01 m, the contact distance).
    """

    def __init__(self, scene: Scene, n_particles: int = 1000,
                 rng: np.random.Generator | int | None = None, *,
                 init: Box | StartRegion | np.ndarray | None = None,
                 model: TouchModel | None = None, likelihood_floor: float = 1e-3,
                 resample_threshold: float = 0.5, resampler: str | Resampler = "systematic",
                 kernel: str = "epanechnikov", jitter_cap: float | None = 0.03,
                 n_moves: int = 2, uniform_fraction: float = 0.01,
                 degeneracy_threshold: float = 0.1, redraw_pool: int = 200,
                 history: int = 400, history_spacing: float = 0.005, move_history: int = 0,
                 regenerate_threshold: float = 0.25, regenerate_factor: int = 10,
                 regenerate_window: int = 1, jump_bayes_factor: float = 0.0,
                 jump_window: int = 10, settle_steps: int = DEFAULT_SETTLE_STEPS,
                 settle_tol: float = 0.02, pool_cell: float = 0.0025,
                 bound_tolerance: float = WALL_TOLERANCE):
        if n_particles < 2:
            raise ValueError("n_particles must be at least 2")
        if kernel not in KERNELS:
            raise ValueError(f"unknown kernel {kernel!r} (known: {', '.join(KERNELS)})")
        if not 0.0 <= uniform_fraction < 1.0:
            raise ValueError("uniform_fraction must be in [0, 1)")
        if redraw_pool < 0:
            raise ValueError("redraw_pool must be >= 0")
        if not bound_tolerance > 0:
            raise ValueError("bound_tolerance must be positive")
        self.bound_tolerance = float(bound_tolerance)
        self._walls: list[tuple[int, float]] = []  # this step's wall observation
        self.scene = scene
        self.n = int(n_particles)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.model = model if model is not None else TouchModel(scene, floor=likelihood_floor)
        self.resample_threshold = float(resample_threshold)
        self.resampler_name = resampler if isinstance(resampler, str) else getattr(
            resampler, "__name__", "custom")
        self._resample = get_resampler(resampler)
        self.kernel = kernel
        self._kernel_sample, h_fn = KERNELS[kernel]
        self.h = h_fn(self.n, 3)
        self.jitter_cap = jitter_cap
        self.n_moves = int(n_moves)
        self.uniform_fraction = float(uniform_fraction)
        self.log_degeneracy = float(np.log(max(degeneracy_threshold, self.model.floor)))
        self.n_uniform = int(round(self.uniform_fraction * self.n))
        if self.uniform_fraction > 0 and self.n_uniform == 0:
            self.n_uniform = 1
        # At least one particle keeps the old belief's (1 - eps) share (with N = 2 and
        # eps >= 0.75 every particle was re-drawn and the rescaling divided by zero).
        self.n_uniform = min(self.n_uniform, self.n - 1)
        self.redraw_pool = int(redraw_pool)
        if history < 0 or move_history < 0 or not history_spacing > 0:
            raise ValueError("history and move_history must be >= 0, history_spacing > 0")
        if not 0.0 <= regenerate_threshold <= 1.0 or regenerate_factor < 1:
            raise ValueError("regenerate_threshold must be in [0, 1], regenerate_factor >= 1")
        if regenerate_window < 1:
            raise ValueError("regenerate_window must be >= 1")
        if not jump_factor_ok(jump_bayes_factor) or jump_window < 1:
            raise ValueError("jump_bayes_factor must be 0 (off) or above 1, jump_window >= 1")
        if settle_steps < 0 or not settle_tol > 0:
            raise ValueError("settle_steps must be >= 0 and settle_tol positive")
        if not pool_cell > 0:
            raise ValueError("pool_cell must be positive")
        self.history = int(history)
        self.history_spacing = float(history_spacing)
        self.move_history = int(move_history)
        self.regenerate_threshold = float(regenerate_threshold)
        self.regenerate_factor = int(regenerate_factor)
        self.regenerate_window = int(regenerate_window)
        self.jump_bayes_factor = float(jump_bayes_factor)
        self.jump_window = int(jump_window)
        self.settle_steps = int(settle_steps)
        self.settle_tol = float(settle_tol)
        self.pool_cell = float(pool_cell)
        self._shell: tuple[Box | None, float] | None = None
        self.reset(init)

    # ------------------------------------------------------------------ state
    def reset(self, init: Box | StartRegion | np.ndarray | None = None) -> None:
        """Start again from ``init`` (see the class docstring), equal weights."""
        self._x = initial_particles(self.scene, self.n, self.rng, init)
        self._born = np.full(self.n, _NEVER)  # the step each particle was re-drawn at
        self.jump_share = 0.0  # posterior weight of the particles descended from re-draws
        self._jump_log_odds: list[float] = []  # its log-odds after each recent update
        self._logw = np.full(self.n, -np.log(self.n))
        self._w: np.ndarray | None = None
        self._clusters: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.n_steps = 0
        self.n_resample = 0
        self.n_reinit = 0
        self._redrawn: np.ndarray | None = None
        self.resampled = False
        self.reinit = False
        self.acceptance = float("nan")
        self.ess_observed = float(self.n)
        self.regenerated = False
        self.n_regenerate = 0
        self.n_jump = 0  # regenerations the jump test triggered (jump_bayes_factor)
        self.n_settle = 0  # regenerations after a feature change settled (settle_steps)
        self._settle_pending = False
        self._recent_z: list[np.ndarray] = []  # the last settle_steps + 1 sensations
        # The sensation of the last regeneration since the pending feature change (None:
        # none since): a settled sensation it already regenerated from is not repeated.
        self._settle_seen: np.ndarray | None = None
        self.log_evidence = 0.0
        self.predictive = 1.0
        self._recent_log_pred: list[float] = []  # since the last regeneration, the window's
        # The motion history: checkpoints (cumulative displacement, sensation, travel, step,
        # evidence) every ``history_spacing`` of travel, the last ``history`` of them.
        self._cum = np.zeros(3)
        self._travel = 0.0
        self._hist_cum: list[np.ndarray] = []
        self._hist_z: list[np.ndarray] = []
        self._hist_travel: list[float] = []
        self._hist_steps: list[int] = []
        self._hist_evidence: list[float] = []
        self._history_truncated = False
        if isinstance(init, StartRegion):
            init = init.box
        if init is None or isinstance(init, Box):
            self._init_box = init
        else:  # given points: their bounding box, grown by 5 mm
            self._init_box = points_box(self._x)

    @property
    def particles(self) -> np.ndarray:
        """(N, 3) particle positions (metres). A view: do not modify."""
        return self._x

    @property
    def log_weights(self) -> np.ndarray:
        """(N,) normalised log-weights."""
        return self._logw

    @property
    def weights(self) -> np.ndarray:
        """(N,) normalised weights."""
        if self._w is None:
            w = np.exp(self._logw)
            self._w = w / w.sum()
        return self._w

    @property
    def ess(self) -> float:
        """Effective sample size 1 / sum w^2, in [1, N]."""
        w = self.weights
        return float(1.0 / np.dot(w, w))

    def mean(self) -> np.ndarray:
        return self.weights @ self._x

    def covariance(self) -> np.ndarray:
        w = self.weights
        d = self._x - w @ self._x
        return (d * w[:, None]).T @ d

    def set_clusters(self, weights: np.ndarray | None, means: np.ndarray | None = None,
                     covariances: np.ndarray | None = None) -> None:
        """Use a mixture (typically the last belief GMM) to localise the regularisation.

        At the next resampling each particle is assigned to its most responsible
        component, and its jitter is scaled by the weighted covariance of the particles of
        that component (with ``h_opt`` for that component's share of the N particles)
        instead of the covariance of the whole cloud. After first contact the belief is a
        thin layer spread over the whole table: the global covariance is wide in x, y and
        thin in z, so the jitter (capped) can spread the few survivors along the table
        without lifting them off it; with several distant modes, each is jittered at its
        own scale rather than blurred by the spread between them. ``None`` clears it.
        """
        if weights is None:
            self._clusters = None
            return
        self._clusters = (np.asarray(weights, dtype=float), np.asarray(means, dtype=float),
                          np.asarray(covariances, dtype=float))

    def _jitter_factors(self) -> tuple[np.ndarray, np.ndarray]:
        """(K, 3, 3) kernel factors and (N,) cluster label of every current particle."""
        w = self.weights
        if self._clusters is None or len(self._clusters[0]) < 2:
            b = jitter_matrix(self.covariance(), self.h, self.jitter_cap, self.kernel)
            return b[None], np.zeros(self.n, dtype=np.int64)
        pi, mu, cov = self._clusters
        k = len(pi)
        logp = component_logpdf(self._x, mu, cov) + np.log(np.maximum(pi, 1e-300))
        lab = np.argmax(logp, axis=1)
        wk, _, s = labelled_moments(self._x, w, lab, k)
        w2k = np.bincount(lab, weights=w * w, minlength=k)
        # Too few distinct particles for a covariance: fall back to the component's own.
        n_eff = wk * wk / np.maximum(w2k, 1e-300)
        thin = n_eff < 5.0
        s[thin] = cov[thin]
        s += 1e-10 * np.eye(3)
        _, h_fn = KERNELS[self.kernel]
        counts = np.maximum(np.rint(self.n * wk), 2)
        h = np.array([h_fn(int(c), 3) for c in counts])
        return jitter_matrix(s, h, self.jitter_cap, self.kernel), lab

    def _set_logw(self, logw: np.ndarray) -> None:
        self._logw = logw - _logsumexp(logw)
        self._w = None

    # ------------------------------------------------------------------ steps
    def predict(self, displacement: Any, noise_std: float) -> None:
        """Move the particles by ``displacement`` (3,) plus N(0, noise_std^2 I) noise, and
        re-draw ``uniform_fraction`` of them uniformly over the workspace."""
        d = np.asarray(displacement, dtype=float).reshape(3)
        if not np.all(np.isfinite(d)):
            raise ValueError("displacement must be finite")
        self._x += d
        self._cum = self._cum + d
        self._travel += float(np.linalg.norm(d))
        if noise_std > 0:
            self._x += self.rng.normal(0.0, float(noise_std), size=self._x.shape)
        m = self.n_uniform
        if m > 0:
            idx = self.rng.choice(self.n, size=m, replace=False)
            w = self.weights
            kept = 1.0 - float(w[idx].sum())
            logw = self._logw.copy()
            if kept > 1e-300:
                logw += np.log((1.0 - self.uniform_fraction) / kept)
            else:  # all the weight sat on the replaced particles: spread it evenly
                logw[:] = np.log((1.0 - self.uniform_fraction) / (self.n - m))
            logw[idx] = np.log(self.uniform_fraction / m)
            self._x[idx] = sample_uniform_feasible(self.scene, self.scene.workspace, m,
                                                   self.rng)
            self._born[idx] = self.n_steps + 1  # the update about to come counts it
            self._set_logw(logw)
            self._redrawn = idx

    def update(self, sensation: Any, bound: Any = None) -> None:
        """Weight by the likelihood of ``sensation`` (4,), reinitialise on total degeneracy,
        resample and move when the ESS is low.

        ``bound`` (3,) of -1 / 0 / +1, optional: the arm is held against the workspace's
        lower / upper wall along that axis (:attr:`blindsearch.control.arm.StepInfo.at_bound`).
        The walls are real to the arm, and where it is held against one is as much an
        observation as a touch: particles farther than ``bound_tolerance`` from that wall
        score the likelihood floor (:func:`wall_loglik`). Without it a belief that puts the
        hand in the air over the table, while the hand is held at the workspace's floor
        beside it, is never contradicted: the hand cannot move, so the particles do not.

        Sets ``resampled``, ``reinit`` and ``ess_observed`` (the ESS after weighting,
        before any resampling: the diagnostic worth logging, since after resampling the
        ESS is N by construction)."""
        z = np.asarray(sensation, dtype=float).reshape(4)
        if not np.all(np.isfinite(z)):
            raise ValueError("sensation must be finite")
        self._walls = walls(self.scene, bound)
        self.n_steps += 1
        self.resampled = False
        self.reinit = False
        self.regenerated = False
        ll = self._loglik(self._x, z)
        redrawn, self._redrawn = self._redrawn, None
        log_z = None
        if self.redraw_pool > 0 and redrawn is not None:
            log_z = self._importance_redraw(redrawn, ll, z)
        degenerate = not np.max(ll) > self.log_degeneracy
        if not degenerate:
            logw = self._logw + ll
            if log_z is not None:
                logw[redrawn] = self._logw[redrawn] + log_z
            # Those who explain the observation may all carry zero weight (they were
            # infeasible last step) while the weighted ones have just become impossible:
            # the posterior is 0/0 (normalising gave NaN weights), the belief is wrong.
            degenerate = not np.max(logw) > -np.inf
        jumped = False
        drawn = self._born > _NEVER if self.jump_bayes_factor > 0 else None
        if drawn is not None and not degenerate and drawn.any():
            # (Without a re-drawn particle the jump is not represented: nothing to test;
            # its odds from zero to the first re-draws' share would look like evidence.)
            self.jump_share = float(np.exp(_logsumexp(logw[drawn]) - _logsumexp(logw)))
            q = min(max(self.jump_share, 1e-9), 1.0 - 1e-9)
            odds = self._jump_log_odds
            odds.append(float(np.log(q / (1.0 - q))))
            del odds[:-(self.jump_window + 1)]
            jumped = odds[-1] - min(odds) > float(np.log(self.jump_bayes_factor))
        # The predictive likelihood of z, sum w p(z | x): how well the belief expected it.
        log_pred = _logsumexp(logw) if not degenerate else self.model.log_floor
        self.predictive = float(np.exp(log_pred))
        if degenerate:
            self.reinit = True
            self.n_reinit += 1
        recent = self._recent_log_pred
        recent.append(float(log_pred))
        del recent[:-self.regenerate_window]
        surprised = degenerate or jumped or (
            float(np.exp(sum(recent))) < self.regenerate_threshold)
        # A settled feature change regenerates only when nothing else did this step.
        settled = self.settle_steps > 0 and self._settled(z) and not surprised
        regenerate = self.regenerate_threshold > 0 and (surprised or settled)
        if regenerate:
            recent.clear()
            self._jump_log_odds.clear()
            self.n_jump += jumped
            self.n_settle += settled
            self._regenerate(z, cloud=jumped or settled)
            if self._settle_pending:
                self._settle_seen = z.copy()
        else:
            if degenerate:
                # Nobody explains the observation: the belief is wrong.
                self._restart_uniform(z)
            else:
                self._set_logw(logw)
                self.ess_observed = self.ess
            if self.ess_observed < self.resample_threshold * self.n:
                self._resample_move(z)
        self.log_evidence += max(log_pred, self.model.log_floor)
        self._remember(z)

    def _settled(self, z: np.ndarray) -> bool:
        """Whether a feature change is pending and the sensation has now settled
        (``settle_steps``); clears the pending change when it has.

        False as well (the change cleared) when the belief was already regenerated since
        the change from this settled sensation (every entry within ``settle_tol``): a
        change felt at once (a tracked hand at 10-20 frames a second meets the table
        between two frames) surprises the belief at the step it happens, and that
        regeneration already weighed the whole history against the settled sensation; a
        second one, a few steps later, would draw again from the same posterior."""
        recent = self._recent_z
        if recent and int(np.argmax(z)) != int(np.argmax(recent[-1])):
            self._settle_pending = True
            self._settle_seen = None
        recent.append(z.copy())
        del recent[:-(self.settle_steps + 1)]
        if not self._settle_pending or len(recent) <= self.settle_steps:
            return False
        if float(np.max(np.abs(np.diff(recent, axis=0)))) >= self.settle_tol:
            return False
        self._settle_pending = False
        seen = self._settle_seen
        return seen is None or float(np.max(np.abs(z - seen))) >= self.settle_tol

    def _loglik(self, points: np.ndarray, z: np.ndarray) -> np.ndarray:
        """This step's log-likelihood: the touch model's, and the wall observation's."""
        ll = self.model.loglik(points, z)
        if self._walls:
            ll = ll + wall_loglik(points, self._walls, self.bound_tolerance,
                                  self.model.log_floor)
        return ll

    # ------------------------------------------------------------------ history
    def _remember(self, z: np.ndarray) -> None:
        """Keep ``z`` as a checkpoint when the hand has moved ``history_spacing`` since the
        last one or the felt feature has changed; keep the last ``history`` of them."""
        if self.history <= 0:
            return
        if self._hist_z:
            moved = self._travel - self._hist_travel[-1] >= self.history_spacing
            changed = int(np.argmax(z)) != int(np.argmax(self._hist_z[-1]))
            if not (moved or changed):
                return
        self._hist_cum.append(self._cum.copy())
        self._hist_z.append(z.copy())
        self._hist_travel.append(self._travel)
        self._hist_steps.append(self.n_steps)
        self._hist_evidence.append(self.log_evidence)
        if len(self._hist_z) > self.history:
            self._history_truncated = True
            for h in (self._hist_cum, self._hist_z, self._hist_travel, self._hist_steps,
                      self._hist_evidence):
                del h[0]

    def history_loglik(self, points: np.ndarray, last: int | None = None) -> np.ndarray:
        """(N,) log-likelihood of the last ``last`` (default all) remembered sensations
        along each point's path back: the recorded displacements undone (the motion noise
        over the window is neglected), each checkpoint's sensation scored there by the
        touch model, at least the floor (a path back through a solid scores the floor).
        On the table's far edge, reached by the same motion, the path back leaves the
        table where the surface was felt: this is what tells a position from its mirror
        images."""
        pts = np.atleast_2d(points)
        out = np.zeros(len(pts))
        k = len(self._hist_z) if last is None else min(int(last), len(self._hist_z))
        floor = self.model.log_floor
        for j in range(len(self._hist_z) - k, len(self._hist_z)):
            back = pts - (self._cum - self._hist_cum[j])
            out += np.maximum(self.model.loglik(back, self._hist_z[j]), floor)
        return out

    def posterior_logdensity(self, points: np.ndarray) -> np.ndarray:
        """(N,) log of the posterior density before this step's observation, up to a
        constant, from the remembered history alone (not from the particles).

        The transition kernel ``(1 - eps) N(x + d, sigma^2) + eps U`` makes the posterior a
        mixture over when the hand last "jumped" (a re-draw from U): either never (the
        initial belief at the path's start, then every checkpoint) or in the interval
        before checkpoint ``k`` (the uniform density, the evidence ``p(z_1..z_k)`` the filter
        had accumulated by then, then the checkpoints after ``k``). With the motion noise
        neglected along the path back, each term is a product of touch likelihoods, and
        the sum is accumulated from the newest checkpoint backwards; candidates that fall
        30 nats below the best are dropped on the way (every further term is smaller).
        The jump terms are what let the truth win after a false belief: its path back
        contradicts the checkpoints before the tip was moved, the false belief's contradicts
        those after.
        """
        pts = np.atleast_2d(points)
        n = len(pts)
        eps = self.uniform_fraction
        log_keep = np.log1p(-eps) if eps > 0 else 0.0
        _, v_f = self._redraw_proposal()
        log_u = -np.log(v_f)
        floor = self.model.log_floor
        total = np.full(n, -np.inf)
        # The candidates still in the race, compacted (their points, running sums and
        # totals), written back to ``total`` as they drop out.
        alive = np.arange(n)
        p_a = pts
        cum_a = np.zeros(n)
        tot_a = np.full(n, -np.inf)
        for j in range(len(self._hist_z) - 1, -1, -1):
            if len(alive) == 0:
                break
            # A jump between checkpoint j - 1 and j, then nothing after it: steps since j.
            s_j = self._hist_steps[j]
            s_prev = self._hist_steps[j - 1] if j > 0 else 0
            back = p_a - (self._cum - self._hist_cum[j])
            cum_a += np.maximum(self.model.loglik(back, self._hist_z[j]), floor)
            c_u = cum_a + log_u
            if eps > 0:
                log_jump = (np.log(-np.expm1((s_j - s_prev) * log_keep))
                            + (self.n_steps - s_j) * log_keep)
                ev = self._hist_evidence[j - 1] if j > 0 else 0.0
                tot_a = np.logaddexp(tot_a, log_jump + ev + log_u + cum_a)
            best = np.max(np.maximum(tot_a, c_u))
            stay = c_u > best - 30.0
            if not stay.all():
                total[alive[~stay]] = tot_a[~stay]
                alive, cum_a, tot_a = alive[stay], cum_a[stay], tot_a[stay]
                p_a = np.compress(stay, p_a, axis=0)
        # No jump since the path's start: the initial belief there.
        if len(alive):
            start = p_a - self._cum
            log_p0 = self._log_prior0(start) if not self._history_truncated else log_u
            tot_a = np.logaddexp(tot_a, self.n_steps * log_keep + cum_a + log_p0)
        total[alive] = tot_a
        return total

    def _log_prior0(self, points: np.ndarray) -> np.ndarray:
        """Log density of the initial belief at ``points`` (uniform over its box)."""
        box = self._init_box
        _, v_f = self._redraw_proposal()
        if box is None:
            return np.where(self.scene.feasible(points), -np.log(v_f), -np.inf)
        inside = within(points, box.lo, box.hi)
        vol = max(float(np.prod(box.hi - box.lo)), 1e-12)
        return np.where(inside & self.scene.feasible(points), -np.log(vol), -np.inf)

    def _regenerate(self, z: np.ndarray, cloud: bool = False) -> None:
        """Draw a new particle set from the posterior as the history gives it.

        Called when the observation surprised the belief (its predictive likelihood
        ``sum w p(z | x)`` fell below ``regenerate_threshold``, or nobody explained it):
        first contact after the air, an edge or a corner found, a false belief found out.
        Those are the moments a handful of particles would survive and their descendants
        become the belief. Instead, ``regenerate_factor * N`` candidates are drawn from
        where the touch says the hand can be (:func:`feature_pool`), weighted by the
        observation and by :meth:`posterior_logdensity` over the proposal's density, and N
        particles are resampled from them and moved. The old particles are not used: the
        history holds what they knew (to ``history`` checkpoints back).

        ``cloud`` (the jump test's and the settled regeneration's): N more candidates are
        drawn around the old particles (resampled, plus N(0, (5 mm)^2 I)), the proposal is
        the mixture of the two, each candidate weighted by its density (the
        deterministic-mixture estimator). A belief that was right is concentrated where
        the pool's candidates are thin (a 1 cm blob gets two of the 10,000 spread over the
        table's contact shell, or none), and its "no jump" term, most of the posterior,
        was lost with them: a right belief regenerated after a slow contact from the pool
        alone was within 1 cm in 12 of 20 seeds (up to 32 cm off), with its own candidates
        in 20.
        """
        m = self.regenerate_factor * self.n
        pool = feature_pool(self.scene, self.pool_cell)
        cand, log_q = pool.sample(z, m, self.rng)
        if cloud:
            cand, log_q = self._with_cloud(pool, z, cand)
        ll = self._loglik(cand, z)
        keep = ll > self.log_degeneracy
        if not np.any(keep):
            keep = np.isfinite(ll)
        cand, lw = np.compress(keep, cand, axis=0), ll[keep] - log_q[keep]
        if len(cand) == 0:  # nothing at all explains it
            self._restart_uniform(z)
            return
        hist = lw + self.posterior_logdensity(cand)
        ok = np.isfinite(hist)
        if np.any(ok):
            cand, lw = np.compress(ok, cand, axis=0), hist[ok]
        # else the model rules out every candidate (no uniform component and an initial
        # belief nothing now explains): the belief was wrong, start from the uniform one.
        w = np.exp(lw - _logsumexp(lw))
        self._x = cand
        self._born = np.full(len(cand), _NEVER)
        self._w = w / w.sum()
        self._logw = np.log(np.maximum(self._w, 1e-300))
        # The candidates' ESS, on the scale of the N particles kept.
        self.ess_observed = float(min(1.0 / np.dot(self._w, self._w), self.n))
        self.regenerated = True
        self.n_regenerate += 1
        self._resample_move(z)

    def _with_cloud(self, pool: Any, z: np.ndarray, cand: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
        """``cand`` and N draws around the current particles, and the log density of the
        equal-count mixture of the pool's proposal and the particles' Gaussian kernel
        density (:meth:`_regenerate`)."""
        sigma = CLOUD_SIGMA
        mc = self.n
        idx = self._resample(self.weights, self.rng, mc)
        cloud = self._x[idx] + self.rng.normal(0.0, sigma, size=(mc, 3))
        pts = np.vstack([cand, cloud])
        centres, counts = np.unique(idx, return_counts=True)
        # The kernel density at every point from the centres within 5 sigma: the pairs
        # from one KD-tree join, summed per point (not a Python loop over the points).
        near = cKDTree(np.take(self._x, centres, axis=0)).sparse_distance_matrix(
            cKDTree(pts), 5.0 * sigma, output_type="ndarray")
        norm = (2.0 * np.pi * sigma * sigma) ** -1.5 / mc
        kern = counts[near["i"]] * np.exp(-0.5 * (near["v"] / sigma) ** 2)
        q_cloud = norm * np.bincount(near["j"], weights=kern, minlength=len(pts))
        q_pool = np.exp(pool.log_density(pts, pool.mixture(z)))
        frac = len(cand) / len(pts)
        with np.errstate(divide="ignore"):
            return pts, np.log(frac * q_pool + (1.0 - frac) * q_cloud)

    def _restart_uniform(self, z: np.ndarray) -> None:
        """Start again from a uniform belief over the feasible workspace weighted by the
        observation ``z`` (equal weights if every new particle is impossible)."""
        self._x = sample_uniform_feasible(self.scene, self.scene.workspace, self.n, self.rng)
        self._born = np.full(self.n, _NEVER)
        ll = self._loglik(self._x, z)
        self._set_logw(ll if np.any(np.isfinite(ll)) else np.zeros(self.n))
        self.ess_observed = self.ess

    def _redraw_proposal(self) -> tuple[Box | None, float]:
        """The pool's second box: the solids' bounding box grown by twice the contact
        distance (clipped to the workspace), where every contact sensation comes from
        (None when it misses the workspace); and the feasible volume of the workspace
        (m^3, midpoint grid), the support of the uniform component."""
        if self._shell is None:
            self._shell = (solids_shell(self.scene),
                           _feasible_volume(self.scene, self.scene.workspace))
        return self._shell

    def _importance_redraw(self, idx: np.ndarray, ll: np.ndarray, z: np.ndarray) -> float:
        """Replace the re-drawn particles ``idx`` by picks from a pool in proportion to
        their importance weights (``ll`` updated in place); returns the log of the pool's
        estimate of ``Z``, the mean likelihood over the feasible workspace, which each pick
        then carries (see ``redraw_pool``).

        The pool is the re-drawn particles (uniform over the feasible workspace F),
        ``redraw_pool / 2`` points uniform over the workspace's box and ``redraw_pool / 2``
        uniform over the box around the solids (where contact is felt), both without
        rejection: an infeasible point has likelihood 0 and is never picked. Each point's
        weight is ``p(z | x) U_F(x) / q(x)`` with ``q`` the pool's mixture density (the
        deterministic-mixture estimator: unbiased for ``Z`` whatever is felt).
        """
        shell, v_f = self._redraw_proposal()
        ws = self.scene.workspace
        m = len(idx)
        n_sh = self.redraw_pool // 2 if shell is not None else 0
        n_ws = self.redraw_pool - n_sh
        extra = self.rng.random((self.redraw_pool, 3))
        extra[:n_ws] = ws.lo + extra[:n_ws] * (ws.hi - ws.lo)
        if n_sh:
            extra[n_ws:] = shell.lo + extra[n_ws:] * (shell.hi - shell.lo)
        pool = np.vstack([self._x[idx], extra])
        pll = np.concatenate([ll[idx], self._loglik(extra, z)])
        n = len(pool)
        # V_F q(x) at feasible x (the only ones with weight): the re-drawn particles'
        # density 1/V_F, the workspace box's 1/V_ws, the solids' box's 1/V_sh inside it.
        vq = m / n + (n_ws / n) * v_f / np.prod(ws.hi - ws.lo)
        if n_sh:
            inside = within(pool, shell.lo, shell.hi)
            vq = vq + (n_sh / n) * inside * v_f / np.prod(shell.hi - shell.lo)
        lw = pll - np.log(vq)
        log_z = _logsumexp(lw) - np.log(n)
        if not np.isfinite(log_z):
            return float(log_z)
        p = np.exp(lw - np.max(lw))
        pick = self._resample(p / p.sum(), self.rng, m)
        self._x[idx] = pool[pick]
        ll[idx] = pll[pick]
        return float(log_z)

    def _resample_move(self, z: np.ndarray) -> None:
        factors, lab = self._jitter_factors()
        idx = self._resample(self.weights, self.rng, self.n)
        # np.take / np.compress: a third of the time of x[idx] / x[mask] on (N, 3) rows.
        x = np.take(self._x, idx, axis=0)
        self._born = self._born[idx]
        lab = lab[idx] if len(factors) > 1 else lab[:self.n]
        if len(factors) == 1:
            b = factors[0]

            def jitter() -> np.ndarray:
                return self._kernel_sample(self.n, 3, self.rng) @ b.T
        else:
            bl = np.take(factors, lab, axis=0)

            def jitter() -> np.ndarray:
                return np.einsum("nij,nj->ni", bl, self._kernel_sample(self.n, 3, self.rng))
        if self.n_moves <= 0:
            x = x + jitter()
            self.acceptance = 1.0
        else:
            ll = self._loglik(x, z)
            hist = bool(self._hist_z) and self.move_history > 0
            hl = self.history_loglik(x, self.move_history) if hist else None
            accepted = 0
            for _ in range(self.n_moves):
                prop = x + jitter()
                llp = self._loglik(prop, z)
                acc = np.log(self.rng.random(self.n)) < llp - ll
                if hist and acc.any():
                    # Delayed acceptance (Christen & Fox 2005): the history, the costly
                    # factor of the target, is scored only for proposals the current
                    # likelihood accepted; the chain's target is their product.
                    i = np.flatnonzero(acc)
                    hlp = self.history_loglik(np.take(prop, i, axis=0), self.move_history)
                    ok = np.log(self.rng.random(len(i))) < hlp - hl[i]
                    acc[i[~ok]] = False
                    hl[i[ok]] = hlp[ok]
                np.copyto(x, prop, where=acc[:, None])
                ll[acc] = llp[acc]
                accepted += int(acc.sum())
            self.acceptance = accepted / (self.n * self.n_moves)
        self._x = x
        self._logw = np.full(self.n, -np.log(self.n))
        self._w = None
        self.resampled = True
        self.n_resample += 1

    def step(self, displacement: Any, noise_std: float, sensation: Any) -> None:
        """``predict`` then ``update``."""
        self.predict(displacement, noise_std)
        self.update(sensation)
