"""Search controllers: belief summary in, commanded fingertip velocity out.

Every controller has one interface (:class:`Controller`)::

    controller.reset(rng)                       # new episode, new random stream
    controller.advance(dt)                      # every control period: time passes
    v = controller.velocity(summary, heading, belief=None)   # (3,) m/s, on belief updates
    controller.observe(percept)                 # every period, after the arm moved

``summary`` is a :class:`blindsearch.belief.BeliefSummary` (x̂, U, H_upper, sigma_max,
the belief GMM, ...), ``heading`` the unit direction the fingertip is moving in now (the
direction-consistency reference of the learned policy; zeros when at rest), ``belief``
the filter's ``(particles, weights)`` for a controller whose ``wants_particles`` is True
(``infogain``; without them it samples the belief GMM of the summary), and ``percept`` a
:class:`~blindsearch.control.percept.Percept` (what the period's motion and touch were).

After each ``velocity`` call ``controller.mode`` names what acted ("gmr", "greedy",
"infogain", or a reflex: "lift", "blocked", "descend", "return"), ``last_weights``
holds the policy's component weights (or None) and ``n_switches`` counts mode switches
so far (strategy switches of the learned policy plus hand-overs of the hybrid).

Speed (method.md section 6, the paper's eq. 11) is the same for all of them:
``nu = clip(kp * |x_g - x̂|, beta_min, beta_max)``, with ``x_g`` the goal block's centre:
see :class:`SpeedLaw`. Names: ``gmr`` (direction-consistent GMR, the learned policy),
``gmr-plain`` (expected value of the conditional), ``greedy`` (straight from x̂ to the
goal), ``hybrid`` (gmr until the policy's rescaled U drops below a threshold, then greedy;
the authors switch at 0.062 of their U scale: :func:`hybrid_threshold`), ``infogain`` (a
one-ply active-belief planner after Algorithm 1 of ``papers/000``; see
:class:`InfoGainController`), ``coastal`` (down to the
table, to its nearest edge, along the edges to the corner nearest the goal, then in: the
thesis's coastal-navigation baseline; see :class:`CoastalController`).

The safety reflexes are not part of any controller: :func:`make_controller` wraps the
controller it builds in a :class:`~blindsearch.control.reflexes.ReflexArbiter` with the
reflexes asked for (by default every reflex for the learned controllers, none for the
baselines; see :mod:`blindsearch.control.reflexes`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from blindsearch.belief import BeliefSummary
from blindsearch.belief.models import TouchModel
from blindsearch.belief.resampling import systematic
from blindsearch.control.percept import Percept
from blindsearch.scene import Scene
from blindsearch.solids import sweep

if TYPE_CHECKING:
    from blindsearch.models import PolicyModel

Particles = tuple[np.ndarray, np.ndarray]
"""The filter's ``(particles (N, 3), weights (N,))``, for a controller that wants them."""

CONTROLLER_NAMES: tuple[str, ...] = ("gmr", "gmr-plain", "greedy", "hybrid", "infogain",
                                     "coastal")
"""Names accepted by :func:`make_controller`."""

NEEDS_MODEL: frozenset[str] = frozenset({"gmr", "gmr-plain", "hybrid"})


@dataclass(frozen=True)
class SpeedLaw:
    """Commanded speed from the believed distance to the goal (the paper's eq. 11).

    ``nu = clip(kp * |x_g - x̂|, beta_min, beta_max)``.

    Parameters
    ----------
    kp : float
        Proportional gain (1/s). 0.5 /s gives the top speed from 10 cm out.
    beta_min : float
        Slowest commanded speed (m/s), so the search never stalls on a wrong x̂.
    beta_max : float
        Fastest commanded speed (m/s): the 5 cm/s the impedance controller is tested at,
        about a slow human hand's speed in the demonstrations.
    """

    kp: float = 0.5
    beta_min: float = 0.01
    beta_max: float = 0.05

    def __post_init__(self) -> None:
        if not (self.kp > 0 and 0 < self.beta_min <= self.beta_max):
            raise ValueError("need kp > 0 and 0 < beta_min <= beta_max")

    def speed(self, x_hat: np.ndarray, goal: np.ndarray) -> float:
        d = float(np.linalg.norm(np.asarray(goal) - np.asarray(x_hat)))
        return float(np.clip(self.kp * d, self.beta_min, self.beta_max))


def _unit(v: np.ndarray) -> np.ndarray | None:
    n = float(np.linalg.norm(v))
    if not np.isfinite(n) or n < 1e-12:
        return None
    return np.asarray(v, dtype=float) / n


class SearchController(Protocol):
    """What the closed loop needs of a controller (:class:`Controller` implements it; a
    policy from elsewhere can too, without subclassing)."""

    name: str
    mode: str
    n_switches: int
    last_weights: np.ndarray | None
    wants_particles: bool

    def reset(self, rng: np.random.Generator) -> None: ...

    def advance(self, dt: float) -> None: ...

    def velocity(self, summary: BeliefSummary, heading: np.ndarray,
                 belief: Particles | None = None) -> np.ndarray: ...

    def observe(self, percept: Percept) -> None: ...

    def u_scaled(self, summary: BeliefSummary) -> float: ...

    def reflex_stats(self) -> dict[str, dict[str, float]]: ...


class Controller:
    """Base class: direction from a subclass, speed from the :class:`SpeedLaw`.

    ``t`` is the controller's clock (seconds since ``reset``, advanced by ``advance``).
    """

    name = "controller"
    wants_particles = False
    """True: ``velocity`` wants the filter's ``(particles, weights)`` as ``belief``."""

    def __init__(self, scene: Scene, speed: SpeedLaw | None = None) -> None:
        self.scene = scene
        self.speed_law = speed or SpeedLaw()
        self.goal = scene.goal_center
        self.mode = self.name
        self.last_weights: np.ndarray | None = None
        self.n_switches = 0
        self.t = 0.0
        self._last_dir = np.zeros(3)
        self.rng = np.random.default_rng(0)

    def reset(self, rng: np.random.Generator) -> None:
        """Start a new episode drawing random choices from ``rng``."""
        self.rng = rng
        self.mode = self.name
        self.last_weights = None
        self.n_switches = 0
        self.t = 0.0
        self._last_dir = np.zeros(3)

    def advance(self, dt: float) -> None:
        """``dt`` seconds passed (the loop calls this every control period)."""
        self.t += dt

    def observe(self, percept: Percept) -> None:
        """What the last period's motion and touch were (the loop calls this every period,
        after the arm moved). The search controllers decide on the belief alone and ignore
        it; the reflex arbiter's detectors read it."""

    def direction(self, summary: BeliefSummary, heading: np.ndarray,
                  belief: Particles | None = None) -> np.ndarray:
        raise NotImplementedError

    def velocity(self, summary: BeliefSummary, heading: np.ndarray,
                 belief: Particles | None = None) -> np.ndarray:
        """Commanded velocity (3,) m/s for the current belief ``summary``."""
        return self._at_speed(summary, self.direction(summary, np.asarray(heading, dtype=float),
                                                      belief))

    def _at_speed(self, summary: BeliefSummary, direction: np.ndarray) -> np.ndarray:
        """``direction`` at the speed law's speed; a degenerate direction keeps going the
        way the last command went."""
        d = _unit(direction)
        if d is None:
            d = self._last_dir
        self._last_dir = d
        return self.speed_law.speed(summary.x_hat, self.goal) * d

    def u_scaled(self, summary: BeliefSummary) -> float:
        """The policy's U in [0, 1] for this belief (NaN for a controller without a model)."""
        return float("nan")

    def reflex_stats(self) -> dict[str, dict[str, float]]:
        """Per-reflex statistics of the episode (none outside a reflex arbiter)."""
        return {}

    def config(self) -> dict[str, Any]:
        """The controller's resolved parameters (for config.json)."""
        return {"name": self.name, "speed": asdict(self.speed_law)}


class GreedyController(Controller):
    """Straight from the believed position x̂ towards the goal block's centre."""

    name = "greedy"

    def direction(self, summary: BeliefSummary, heading: np.ndarray,
                  belief: Particles | None = None) -> np.ndarray:
        self.mode = "greedy"
        return self.goal - np.asarray(summary.x_hat, dtype=float)


class GMRController(Controller):
    """The learned policy: GMR on the 7-D model conditioned on (x̂, U).

    Parameters
    ----------
    model : blindsearch.models.PolicyModel
        The policy; ``model.u_feature`` names the BeliefSummary field that feeds U (raw; the
        policy rescales it with ``model.u_bounds``).
    plain : bool
        Plain GMR (expected value of the conditional; averages opposite strategies) instead
        of the direction-consistent one.
    temperature : float
        Direction-consistency temperature (1 = the paper's factor).
    gmr_params : dict
        Passed on to :class:`blindsearch.models.DirectionConsistentGMR`.
    u_floor, frame_offset
        The transforms of the policy's input (:meth:`blindsearch.models.PolicyModel.policy_input`):
        condition on ``max(U, u_floor)`` ("auto", the default: the model's recorded
        floor) and on x̂ + ``frame_offset``.
    """

    def __init__(self, model: PolicyModel, scene: Scene, speed: SpeedLaw | None = None,
                 plain: bool = False, temperature: float = 1.0,
                 gmr_params: dict[str, Any] | None = None, u_floor: float | str | None = "auto",
                 frame_offset: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        super().__init__(scene, speed)
        self.model = model
        self.input = model.policy_input(u_floor=u_floor, frame_offset=frame_offset)
        self.plain = plain
        self.name = "gmr-plain" if plain else "gmr"
        self.temperature = float(temperature)
        self.gmr_params = dict(gmr_params or {})
        self._policy = None
        self._switch_base = 0

    def reset(self, rng: np.random.Generator) -> None:
        super().reset(rng)
        self._switch_base = 0
        from blindsearch.models import DirectionConsistentGMR, PlainGMR

        if self.plain:
            self._policy = PlainGMR(self.model)
        else:
            self._policy = DirectionConsistentGMR(self.model, rng=rng,
                                                  temperature=self.temperature,
                                                  **self.gmr_params)

    def raw_u(self, summary: BeliefSummary) -> float:
        """The raw value of the model's U feature in this belief."""
        return float(getattr(summary, self.input.u_feature))

    def u_scaled(self, summary: BeliefSummary) -> float:
        return float(self.model.scale_u(self.raw_u(summary)))

    def direction(self, summary: BeliefSummary, heading: np.ndarray,
                  belief: Particles | None = None) -> np.ndarray:
        if self._policy is None:
            raise RuntimeError("call reset(rng) before the first step")
        self.mode = self.name
        x, u = self.input(summary.x_hat, self.raw_u(summary))
        d = self._policy.direction(x, u, heading)
        self.last_weights = self._policy.last_weights
        self.n_switches = self._switch_base + self._policy.n_switches
        return d

    def config(self) -> dict[str, Any]:
        return {**super().config(), "temperature": self.temperature,
                "gmr_params": self.gmr_params, **self.input.config()}


AUTHORS_HYBRID_THRESHOLD = 0.062
"""The authors' hybrid switches when their rescaled U drops below this."""


def hybrid_threshold(model: PolicyModel) -> float:
    """The authors' switch, carried to ``model``'s own U scale: the raw U at which their
    hybrid switches, read through the U map this project gives their models
    (:data:`blindsearch.models.chambrier.DEFAULT_U_BOUNDS`: 0.062 of the way from a belief
    3 mm wide to one uniform over the workspace, -12.41 nats of ``H_upper``, a belief about
    4 mm wide), rescaled by ``model.u_bounds``. On the authors' own models (imported with
    those bounds) this is exactly 0.062; on a model fitted here, whose U range comes from
    its training triples, it is the same belief width, not the same fraction of a different
    range (0.062 of ``data/policy_model``'s -14.4..-0.6 nats would be -13.5 nats, narrower
    than any belief the robot's filter reaches, and the hybrid would never switch)."""
    from blindsearch.models.chambrier import DEFAULT_U_BOUNDS

    lo, hi = DEFAULT_U_BOUNDS.get(model.u_feature, DEFAULT_U_BOUNDS["H_upper"])
    raw = lo + AUTHORS_HYBRID_THRESHOLD * (hi - lo)
    return float(model.scale_u(raw))


class HybridController(GMRController):
    """The learned policy until localised, then greedy (the paper's hybrid).

    Switches to greedy when the policy's rescaled U (``model.scale_u``, in [0, 1]) drops
    below ``threshold``, and back to the policy when it rises above ``threshold +
    hysteresis`` (a false belief discovered: U grows again). Each hand-over counts as a
    mode switch. ``threshold="auto"`` (the default) is :func:`hybrid_threshold`: the
    authors' 0.062 carried to the model's U scale. Other keyword arguments are
    :class:`GMRController`'s.
    """

    def __init__(self, model: PolicyModel, scene: Scene, speed: SpeedLaw | None = None,
                 threshold: float | str = "auto", hysteresis: float = 0.05,
                 **gmr: Any) -> None:
        super().__init__(model, scene, speed, plain=False, **gmr)
        self.name = "hybrid"
        if threshold == "auto":
            threshold = hybrid_threshold(model)
        elif isinstance(threshold, str):
            raise ValueError(f"threshold must be a number or 'auto', got {threshold!r}")
        self.threshold = float(threshold)
        self.hysteresis = float(hysteresis)
        self._greedy = False
        self._handovers = 0

    def reset(self, rng: np.random.Generator) -> None:
        super().reset(rng)
        self._greedy = False
        self._handovers = 0

    def direction(self, summary: BeliefSummary, heading: np.ndarray,
                  belief: Particles | None = None) -> np.ndarray:
        u = self.u_scaled(summary)
        if not self._greedy and u < self.threshold:
            self._greedy, self._handovers = True, self._handovers + 1
        elif self._greedy and u > self.threshold + self.hysteresis:
            self._greedy, self._handovers = False, self._handovers + 1
            # a fresh strategy for the new search; keep the switches counted so far
            self._switch_base += self._policy.n_switches
            self._policy.reset()
        if self._greedy:
            self.mode = "greedy"
            self.last_weights = None
            self.n_switches = self._handovers + self._switch_base + self._policy.n_switches
            return self.goal - np.asarray(summary.x_hat, dtype=float)
        d = super().direction(summary, heading, belief)
        self.mode = "gmr"
        self.n_switches += self._handovers
        return d

    def config(self) -> dict[str, Any]:
        return {**super().config(), "threshold": self.threshold, "hysteresis": self.hysteresis}


# ---------------------------------------------------------------------------- infogain
def _candidate_directions(n_azimuth: int = 8, tilt_deg: float = 45.0) -> np.ndarray:
    """Unit directions: n horizontal, n tilted down by ``tilt_deg``, straight down and up."""
    az = 2.0 * np.pi * np.arange(n_azimuth) / n_azimuth
    flat = np.stack([np.cos(az), np.sin(az), np.zeros_like(az)], axis=1)
    t = np.deg2rad(tilt_deg)
    down = np.stack([np.cos(t) * np.cos(az), np.cos(t) * np.sin(az),
                     -np.sin(t) * np.ones_like(az)], axis=1)
    return np.vstack([flat, down, [[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]]])


def voxel_entropy(points: np.ndarray, weights: np.ndarray, voxel: float) -> np.ndarray:
    """Differential entropy (nats) of weighted point sets, from a voxel histogram.

    ``points`` (N, 3), ``weights`` (..., N) normalised along the last axis; returns (...,).
    ``H = -sum_b p_b log p_b + 3 log voxel``: it counts both spread and number of modes.
    """
    keys = np.floor(points / voxel).astype(np.int64)
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    nb = int(inv.max()) + 1
    w2 = np.atleast_2d(weights)
    p = np.zeros((w2.shape[0], nb))
    for r in range(w2.shape[0]):
        p[r] = np.bincount(inv, weights=w2[r], minlength=nb)
    h = -np.sum(np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0), axis=1)
    h = h + 3.0 * np.log(voxel)
    return h.reshape(np.shape(weights)[:-1])


class InfoGainController(Controller):
    """One-ply (or n-ply) active-belief planner (Algorithm 1 of ``papers/000``).

    Every ``replan_period`` seconds, for each candidate direction ``a`` (8 horizontal, 8
    tilted down, down, up, and straight at the goal):

    1. draw ``n_particles`` equally weighted particles from the belief (systematic
       resampling of the filter's particles, or samples of the belief GMM, feasible only);
    2. move every particle ``step`` metres along ``a``, sliding on the solids (the
       predicted belief b̄);
    3. take ``n_hypotheses`` of them as possible true positions, predict the sensations
       each would feel at ``n_obs`` points along its move (``Scene.sensation``), and
       update a copy of the weights with the same ``1 - JSD`` likelihood the filter uses;
    4. score ``E[H(b̄) - H(b')] - distance_cost * (E|x_g - x'| - E|x_g - x|)``, with H a
       voxel histogram entropy (nats) and the distances expected over the belief's
       particles before (x) and after (x') the move.

    The distance cost (nats per metre of expected progress) trades information against
    progress: a binary touch outcome is worth at most log 2 = 0.69 nats, so with the
    default 5 nats/m a 5 cm step towards the goal (0.25 nats) does not drown a decisive
    touch, and once localised (no gain anywhere) the planner goes to the goal.

    The direction with the best score is held until the next re-plan. With ``plies > 1``
    each hypothesis's posterior is the prior of the next ply (recursive, as the paper
    describes; the cost grows as candidates ** plies).

    Parameters are named; defaults keep one plan at a few ms.
    """

    name = "infogain"
    wants_particles = True

    def __init__(self, scene: Scene, speed: SpeedLaw | None = None, step: float = 0.05,
                 n_obs: int = 3, n_particles: int = 150, n_hypotheses: int = 12,
                 distance_cost: float = 5.0, voxel: float = 0.01, plies: int = 1,
                 replan_period: float = 0.25, n_azimuth: int = 8,
                 likelihood_floor: float = 1e-3) -> None:
        super().__init__(scene, speed)
        if plies < 1 or n_obs < 1 or n_particles < 2 or n_hypotheses < 1:
            raise ValueError("plies, n_obs, n_hypotheses >= 1 and n_particles >= 2 needed")
        self.step = float(step)
        self.n_obs = int(n_obs)
        self.n_particles = int(n_particles)
        self.n_hypotheses = int(n_hypotheses)
        self.distance_cost = float(distance_cost)
        self.voxel = float(voxel)
        self.plies = int(plies)
        self.replan_period = float(replan_period)
        self.n_azimuth = int(n_azimuth)
        self.likelihood_floor = float(likelihood_floor)
        self._dirs = _candidate_directions(n_azimuth)
        self._lo = np.array([b.lo for b in scene.boxes])
        self._hi = np.array([b.hi for b in scene.boxes])
        self._touch = TouchModel(scene, floor=self.likelihood_floor)
        self._plan_t = -np.inf
        self._held: np.ndarray | None = None
        self.last_scores: np.ndarray | None = None

    def reset(self, rng: np.random.Generator) -> None:
        super().reset(rng)
        self._plan_t = -np.inf
        self._held = None
        self.last_scores = None

    # -- belief samples
    def _draw(self, summary: BeliefSummary, belief: Particles | None) -> np.ndarray:
        n = self.n_particles
        if belief is not None:
            parts, w = belief
            return np.asarray(parts, dtype=float)[systematic(np.asarray(w, dtype=float),
                                                             self.rng, n)]
        wts = np.asarray(summary.weights, dtype=float)
        means = np.asarray(summary.means, dtype=float)
        covs = np.asarray(summary.covariances, dtype=float)
        out = np.empty((0, 3))
        for _ in range(10):
            k = self.rng.choice(len(wts), size=2 * n, p=wts / wts.sum())
            z = self.rng.standard_normal((2 * n, 3))
            chol = np.linalg.cholesky(covs + 1e-12 * np.eye(3))
            pts = means[k] + np.einsum("nij,nj->ni", chol[k], z)
            out = np.vstack([out, pts[self.scene.feasible(pts)]])
            if len(out) >= n:
                break
        if len(out) == 0:
            return np.repeat(np.asarray(summary.x_hat, dtype=float)[None], n, axis=0)
        return out[:n] if len(out) >= n else out[self.rng.integers(0, len(out), n)]

    # -- one ply
    def _ply(self, pts: np.ndarray, logw: np.ndarray, x_hat: np.ndarray,
             depth: int) -> tuple[np.ndarray, np.ndarray]:
        """Scores (A,) of every candidate from belief (pts, logw); and the best ply-total."""
        w = np.exp(logw - logw.max())
        w /= w.sum()
        n = len(pts)
        # Expected distance to the goal under the belief (not from x̂ alone: x̂ jumps
        # between the modes of a multimodal belief, the expectation does not).
        dist0 = float(np.sum(w * np.linalg.norm(self.goal - pts, axis=1)))
        to_goal = _unit(self.goal - x_hat)
        dirs = self._dirs if to_goal is None else np.vstack([self._dirs, to_goal])
        scores = np.empty(len(dirs))
        fracs = np.arange(1, self.n_obs + 1) / self.n_obs
        # Every candidate's move, at n_obs points along it, for every particle, in one slide
        # on the solids (the probe's own physics): (A, n_obs, n, 3), and the sensations
        # there (A, n_obs, n, 4).
        disp = (fracs[:, None] * self.step)[None, :, None, :] * dirs[:, None, None, :]
        start = np.broadcast_to(pts, disp.shape[:2] + pts.shape).reshape(-1, 3)
        ends, _ = sweep(start, np.broadcast_to(disp, disp.shape[:2] + pts.shape).reshape(-1, 3),
                        self._lo, self._hi)
        ends = np.clip(ends, self.scene.workspace.lo, self.scene.workspace.hi)
        virt_all = self.scene.sensation(ends).reshape(len(dirs), self.n_obs, n, 4)
        ends = ends.reshape(len(dirs), self.n_obs, n, 3)
        if depth > 1:  # where x̂ would be after each move: the next ply's x̂
            x_next_all, _ = sweep(np.broadcast_to(x_hat, dirs.shape), self.step * dirs,
                                  self._lo, self._hi)
        for a in range(len(dirs)):
            moved, virt = ends[a, -1], virt_all[a]
            h_prior = float(voxel_entropy(moved, w, self.voxel))
            hyp = self.rng.choice(n, size=min(self.n_hypotheses, n), replace=True, p=w)
            # log-likelihood of each hypothesis's sensation sequence at every particle
            ll = np.zeros((len(hyp), n))
            for o in range(self.n_obs):
                ll += self._touch.loglik_between(virt[o][hyp][:, None, :], virt[o][None, :, :])
            post = logw[None, :] + ll
            post -= post.max(axis=1, keepdims=True)
            pw = np.exp(post)
            pw /= pw.sum(axis=1, keepdims=True)
            h_post = voxel_entropy(moved, pw, self.voxel)
            gain = h_prior - float(np.mean(h_post))
            progress = float(np.sum(w * np.linalg.norm(self.goal - moved, axis=1))) - dist0
            scores[a] = gain - self.distance_cost * progress
            if depth > 1:
                # recursive: the mean over hypotheses of the best next-ply score
                nxt = []
                for j in range(len(hyp)):
                    s, _ = self._ply(moved, np.log(np.maximum(pw[j], 1e-300)), x_next_all[a],
                                     depth - 1)
                    nxt.append(s.max())
                scores[a] += float(np.mean(nxt))
        return scores, dirs

    def direction(self, summary: BeliefSummary, heading: np.ndarray,
                  belief: Particles | None = None) -> np.ndarray:
        self.mode = "infogain"
        if self._held is not None and self.t - self._plan_t < self.replan_period:
            return self._held
        pts = self._draw(summary, belief)
        logw = np.zeros(len(pts))
        scores, dirs = self._ply(pts, logw, np.asarray(summary.x_hat, dtype=float), self.plies)
        self.last_scores = scores
        best = int(np.argmax(scores))
        new = dirs[best]
        if self._held is not None and float(np.dot(new, self._held)) < 0.99:
            self.n_switches += 1
        self._held = new
        self._plan_t = self.t
        return new

    def config(self) -> dict[str, Any]:
        return {**super().config(), "step": self.step, "n_obs": self.n_obs,
                "n_particles": self.n_particles, "n_hypotheses": self.n_hypotheses,
                "distance_cost": self.distance_cost, "voxel": self.voxel,
                "plies": self.plies, "replan_period": self.replan_period,
                "n_azimuth": self.n_azimuth, "likelihood_floor": self.likelihood_floor}


# ---------------------------------------------------------------------------- coastal
class CoastalController(Controller):
    """Coastal navigation (Roy & Thrun): keep to where touch tells the most, the table's
    edges, and cross open surface only from the corner nearest the goal.

    The thesis's third comparator. Phases, decided on the believed position x̂ alone:

    1. **down**: x̂ more than ``contact`` above the top, over the table: straight down;
       beside the table (or below its top): towards the point ``inset`` inside the
       nearest rim, ``contact`` above the top;
    2. **to the edge**: on the top, away from the rim: towards the nearest rim point
       (``inset`` inside it), pressing down a little so the surface stays felt;
    3. **along the edge**: within ``edge_band`` of the rim: along the rim, the shorter way
       round, towards the table corner nearest the goal, held ``inset`` inside the rim;
    4. **in**: within ``corner_radius`` of that corner: straight to the goal (greedy), and
       it stays in this phase until x̂ leaves the top.

    ``mode`` is always ``"coastal"``; ``phase`` names the phase; each change of phase
    counts as a switch.
    """

    name = "coastal"

    def __init__(self, scene: Scene, speed: SpeedLaw | None = None, inset: float = 0.003,
                 edge_band: float = 0.01, corner_radius: float = 0.02,
                 contact: float = 0.01, press: float = 0.3) -> None:
        super().__init__(scene, speed)
        for k, v in (("inset", inset), ("edge_band", edge_band),
                     ("corner_radius", corner_radius), ("contact", contact)):
            if not v > 0:
                raise ValueError(f"{k} must be positive, got {v}")
        if not 0 <= press <= 1:
            raise ValueError(f"press must be in [0, 1], got {press}")
        self.inset, self.edge_band = float(inset), float(edge_band)
        self.corner_radius, self.contact, self.press = (float(corner_radius), float(contact),
                                                        float(press))
        t = scene.table
        self._lo, self._hi = t.lo[:2] + self.inset, t.hi[:2] - self.inset
        self._top = scene.table_top
        g = scene.goal_center[:2]
        corners = np.array([[x, y] for x in (self._lo[0], self._hi[0])
                            for y in (self._lo[1], self._hi[1])])
        self.corner = corners[int(np.argmin(np.linalg.norm(corners - g, axis=1)))]
        self.phase = "down"

    def reset(self, rng: np.random.Generator) -> None:
        super().reset(rng)
        self.phase = "down"

    def _rim(self, xy: np.ndarray) -> tuple[np.ndarray, int]:
        """The nearest point of the inset rim to ``xy`` and the axis it runs along (0: an
        edge along x, at fixed y; 1: along y)."""
        c = np.clip(xy, self._lo, self._hi)
        gaps = np.array([c[0] - self._lo[0], self._hi[0] - c[0], c[1] - self._lo[1],
                         self._hi[1] - c[1]])
        k = int(np.argmin(gaps))
        r = c.copy()
        r[k // 2] = (self._lo, self._hi)[k % 2][k // 2]
        return r, 1 - k // 2

    def _perimeter(self, xy: np.ndarray) -> float:
        """Arc length of a rim point, counter-clockwise from the (lo, lo) corner."""
        (x0, y0), (x1, y1) = self._lo, self._hi
        w, h = x1 - x0, y1 - y0
        x, y = xy
        if abs(y - y0) < 1e-9:
            return x - x0
        if abs(x - x1) < 1e-9:
            return w + (y - y0)
        if abs(y - y1) < 1e-9:
            return w + h + (x1 - x)
        return 2 * w + h + (y1 - y)

    def _set(self, phase: str) -> None:
        if phase != self.phase:
            self.n_switches += 1
            self.phase = phase

    def direction(self, summary: BeliefSummary, heading: np.ndarray,
                  belief: Particles | None = None) -> np.ndarray:
        self.mode = "coastal"
        x = np.asarray(summary.x_hat, dtype=float)
        xy, above = x[:2], x[2] - self._top
        over = bool(np.all(xy >= self._lo - self.inset) and np.all(xy <= self._hi + self.inset))
        if not over or above < -self.contact:  # beside or below the top: back onto it
            self._set("down")
            r, _ = self._rim(xy)
            return np.array([*(r - xy), self._top + self.contact - x[2]])
        if above > self.contact and self.phase != "in":
            self._set("down")
            return np.array([0.0, 0.0, -1.0])
        down = np.array([0.0, 0.0, -self.press])
        if self.phase == "in" or np.linalg.norm(xy - self.corner) < self.corner_radius:
            self._set("in")
            return self.goal - x
        r, axis = self._rim(xy)
        to_rim = r - xy
        if np.linalg.norm(to_rim) > self.edge_band and self.phase != "along":
            self._set("to edge")
            return np.array([*to_rim, 0.0]) / max(np.linalg.norm(to_rim), 1e-9) + down
        self._set("along")
        # the shorter way round the rim to the corner
        (x0, y0), (x1, y1) = self._lo, self._hi
        per = 2 * ((x1 - x0) + (y1 - y0))
        ds = (self._perimeter(self.corner) - self._perimeter(r)) % per
        ccw = ds <= per / 2
        # counter-clockwise tangent on each side: +x on y0, +y on x1, -x on y1, -y on x0
        t = np.zeros(2)
        if axis == 0:
            t[0] = 1.0 if abs(r[1] - y0) < 1e-9 else -1.0
        else:
            t[1] = 1.0 if abs(r[0] - x1) < 1e-9 else -1.0
        if not ccw:
            t = -t
        return np.array([*(t + to_rim / self.edge_band), 0.0]) + down

    def config(self) -> dict[str, Any]:
        return {**super().config(), "inset": self.inset, "edge_band": self.edge_band,
                "corner_radius": self.corner_radius, "contact": self.contact,
                "press": self.press}


# ---------------------------------------------------------------------------- factory
def make_controller(name: str, model: PolicyModel | None = None, scene: Scene | None = None,
                    reflexes: str | Sequence[Any] | None = "default",
                    **params: Any) -> Controller:
    """Build a controller by name, wrapped in its safety reflexes.

    Parameters
    ----------
    name : str
        One of :data:`CONTROLLER_NAMES`.
    model : PolicyModel, optional
        The learned policy (needed by ``gmr``, ``gmr-plain`` and ``hybrid``).
    scene : Scene, optional
        The map (default :meth:`Scene.default`).
    reflexes : str, None or a sequence
        The safety reflexes around the controller, in priority order: "default" (every
        reflex with its default settings for the learned controllers ``gmr``,
        ``gmr-plain`` and ``hybrid``, none for the baselines, as in the paper), "all"
        (every reflex, any controller), "none", None or ``()`` (none), names separated by
        commas (:func:`~blindsearch.control.reflexes.reflex_names`), or a spec for
        :func:`blindsearch.control.reflexes.make_reflexes` (names, settings dicts or
        reflex objects). With any reflex the result is a
        :class:`~blindsearch.control.reflexes.ReflexArbiter` around the controller.
    **params
        ``kp``, ``beta_min``, ``beta_max`` (the speed law) and the controller's own
        keyword arguments (``temperature``, ``threshold``, ``u_floor``, ``step``, ...).
    """
    from blindsearch.control.reflexes import ReflexArbiter, make_reflexes, reflex_names
    from blindsearch.errors import BadInput

    scene = scene or Scene.default()
    speed_keys = {"kp", "beta_min", "beta_max"}
    speed = SpeedLaw(**{k: float(params.pop(k)) for k in list(params) if k in speed_keys})
    if name not in CONTROLLER_NAMES:
        raise BadInput(f"unknown controller '{name}' (known: {', '.join(CONTROLLER_NAMES)})")
    if name in NEEDS_MODEL and model is None:
        raise BadInput(f"controller '{name}' needs a policy model")
    try:
        if isinstance(reflexes, str):
            reflexes = reflex_names(reflexes, name)
        if name == "greedy":
            inner: Controller = GreedyController(scene, speed, **params)
        elif name == "infogain":
            inner = InfoGainController(scene, speed, **params)
        elif name == "coastal":
            inner = CoastalController(scene, speed, **params)
        elif name == "hybrid":
            inner = HybridController(model, scene, speed, **params)
        else:
            inner = GMRController(model, scene, speed, plain=(name == "gmr-plain"), **params)
        layer = make_reflexes(reflexes, scene)
    except (TypeError, ValueError) as e:
        raise BadInput(f"bad parameter for controller '{name}': {e}") from None
    return ReflexArbiter(inner, layer) if layer else inner
