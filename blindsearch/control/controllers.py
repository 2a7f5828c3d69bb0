"""Search controllers: belief summary in, commanded fingertip velocity out.

Every controller has one interface::

    controller.reset(rng)                       # new episode, new random stream
    v = controller.velocity(summary, heading, belief=None)   # (3,) m/s

``summary`` is a :class:`blindsearch.belief.BeliefSummary` (x̂, U, H_upper, sigma_max,
the belief GMM, ...), ``heading`` the unit direction the fingertip is moving in now (the
direction-consistency reference of the learned policy; zeros when at rest) and
``belief`` optionally the filter's ``(particles, weights)`` (only ``infogain`` uses it;
without it, it samples the belief GMM of the summary).

After each call ``controller.mode`` names what acted ("gmr", "greedy", "infogain"),
``controller.last_weights`` holds the policy's component weights (or None) and
``controller.n_switches`` counts mode switches so far (strategy switches of the learned
policy plus hand-overs of the hybrid).

Speed (method.md section 6, the paper's eq. 11) is the same for all of them:
``nu = clip(kp * |x_g - x̂|, beta_min, beta_max)``, with ``x_g`` the goal block's centre:
see :class:`SpeedLaw`. Names: ``gmr`` (direction-consistent GMR, the learned policy),
``gmr-plain`` (expected value of the conditional), ``greedy`` (straight from x̂ to the
goal), ``hybrid`` (gmr until the policy's rescaled U drops below a threshold, then greedy;
the authors switch at 0.062), ``infogain`` (a one-ply active-belief planner after
Algorithm 1 of ``papers/000``; see :class:`InfoGainController`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from blindsearch.scene import Scene

CONTROLLER_NAMES: tuple[str, ...] = ("gmr", "gmr-plain", "greedy", "hybrid", "infogain")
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


class Controller:
    """Base class: direction from a subclass, speed from the :class:`SpeedLaw`."""

    name = "controller"

    def __init__(self, scene: Scene, speed: SpeedLaw | None = None) -> None:
        self.scene = scene
        self.speed_law = speed or SpeedLaw()
        self.goal = scene.goal_center
        self.mode = self.name
        self.last_weights: np.ndarray | None = None
        self.n_switches = 0
        self._last_dir = np.zeros(3)
        self.rng = np.random.default_rng(0)

    def reset(self, rng: np.random.Generator) -> None:
        """Start a new episode drawing random choices from ``rng``."""
        self.rng = rng
        self.mode = self.name
        self.last_weights = None
        self.n_switches = 0
        self._last_dir = np.zeros(3)

    def direction(self, summary: Any, heading: np.ndarray, belief: Any = None) -> np.ndarray:
        raise NotImplementedError

    def velocity(self, summary: Any, heading: np.ndarray, belief: Any = None) -> np.ndarray:
        """Commanded velocity (3,) m/s for the current belief ``summary``."""
        d = _unit(self.direction(summary, np.asarray(heading, dtype=float), belief))
        if d is None:  # a degenerate output: keep going the way we went
            d = self._last_dir
        self._last_dir = d
        return self.speed_law.speed(summary.x_hat, self.goal) * d

    def config(self) -> dict[str, Any]:
        """The controller's resolved parameters (for config.json)."""
        return {"name": self.name, "speed": asdict(self.speed_law)}


class GreedyController(Controller):
    """Straight from the believed position x̂ towards the goal block's centre."""

    name = "greedy"

    def direction(self, summary: Any, heading: np.ndarray, belief: Any = None) -> np.ndarray:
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
    blocked_after, blocked_hold : float
        The fallback when the arm is held back without contact (see :meth:`notify_blocked`).
    lift_after, lift_hold : float
        Pushed sideways against a solid without moving for ``lift_after`` seconds, lift
        straight up for ``lift_hold`` seconds (see :meth:`notify_pressed`); 0 disables.
    wall_after, over_rim : float
        Against a side face of the table (the contact force within 60 degrees of
        horizontal) for ``wall_after`` seconds, lift for ``lift_hold`` seconds up and
        towards the face (horizontal part ``over_rim`` of the vertical one): over the rim
        (see :meth:`notify_wall`); ``wall_after = 0`` disables.
    fallback_on_top : bool
        The blocked fallback heads for the goal's footprint on the table's top (default)
        rather than for the block's centre, 1.25 cm above it: a tip flying at the centre's
        height over the top is at the contact distance, where the touch is half surface,
        half air, and in 6 of 7 failed WAM runs the belief jumped to another hypothesis
        there; on the top, touch keeps it (docs/control.md). The return guard keeps the
        centre: from beside the table, below its top, it must clear the rim.
    air_after : float
        Nothing felt for ``air_after`` seconds while x̂ is over the table's footprint and
        above its top: go straight down until something is felt (see :meth:`notify_air`);
        0 disables.
    return_below : float or None
        Believed off the table's footprint (by more than ``return_margin``) and more than
        this far below its top, head for the goal instead of the policy until x̂ is back
        over the footprint or above the top (see :meth:`_guard`); None disables.
    return_margin : float
        How far beyond the footprint x̂ must be for the return guard (default 1 cm, the
        contact distance: a tip touching the side face is not beside the table).
    u_floor : float, "auto" or None
        Condition the policy on ``max(rescaled U, u_floor)``. "auto" (default): the
        model's ``u_floor`` (``blindsearch fit`` records the 10 % quantile of the training
        U; an imported model has none: no floor); None: no floor. The robot's odometry is
        precise, so it localises more tightly than the demonstrators and its U runs below
        their data; there the conditional is decided by the U tails of a few broad,
        table-wide components and can point away from the goal, or up, off the table
        (docs/control.md). The logged U and the hybrid's switch are not affected.
    frame_offset : (3,) array
        Added to x̂ before the model is conditioned: the model's position frame relative to
        the table frame of the tip centre (e.g. a model learned from a tracked hand whose
        marker sits higher above the table than the robot's fingertip centre).
    """

    def __init__(self, model: Any, scene: Scene, speed: SpeedLaw | None = None,
                 plain: bool = False, temperature: float = 1.0,
                 gmr_params: dict[str, Any] | None = None, blocked_after: float = 1.0,
                 blocked_hold: float = 10.0, frame_offset: Any = (0.0, 0.0, 0.0),
                 lift_after: float = 1.0, lift_hold: float = 1.0,
                 return_below: float | None = 0.01, return_margin: float = 0.01,
                 u_floor: float | str | None = "auto", wall_after: float = 0.5,
                 over_rim: float = 0.5, air_after: float = 5.0,
                 fallback_on_top: bool = True) -> None:
        super().__init__(scene, speed)
        self.model = model
        self.frame_offset = np.asarray(frame_offset, dtype=float).reshape(3)
        self.plain = plain
        self.name = "gmr-plain" if plain else "gmr"
        self.temperature = float(temperature)
        self.gmr_params = dict(gmr_params or {})
        self.u_feature = getattr(model, "u_feature", "H_upper")
        if blocked_after < 0 or blocked_hold < 0:
            raise ValueError("blocked_after and blocked_hold must be >= 0")
        self.blocked_after = float(blocked_after)
        self.blocked_hold = float(blocked_hold)
        if lift_after < 0 or lift_hold < 0:
            raise ValueError("lift_after and lift_hold must be >= 0")
        self.lift_after = float(lift_after)
        self.lift_hold = float(lift_hold)
        if wall_after < 0 or over_rim < 0:
            raise ValueError("wall_after and over_rim must be >= 0")
        self.wall_after = float(wall_after)
        self.over_rim = float(over_rim)
        if air_after < 0:
            raise ValueError("air_after must be >= 0")
        self.air_after = float(air_after)
        self.fallback_on_top = bool(fallback_on_top)
        self.fallback_target = self.goal.copy()
        if self.fallback_on_top:
            self.fallback_target[2] = scene.table_top
        self.return_below = None if return_below is None else float(return_below)
        if return_margin < 0:
            raise ValueError("return_margin must be >= 0")
        self.return_margin = float(return_margin)
        if isinstance(u_floor, str):
            if u_floor != "auto":
                raise ValueError(f"u_floor must be a number, 'auto' or None, got {u_floor!r}")
            u_floor = getattr(model, "u_floor", None)
        if u_floor is not None and not 0.0 <= u_floor <= 1.0:
            raise ValueError("u_floor must be in [0, 1]")
        self.u_floor = None if u_floor is None else float(u_floor)
        self._policy = None
        self._clear_episode()

    def _clear_episode(self) -> None:
        """The per-episode clock, fallback timers and counters."""
        self._switch_base = 0
        self._t = 0.0
        self._fallback_until = -np.inf
        self._lift_until = -np.inf
        self._lift_dir = np.array([0.0, 0.0, 1.0])
        self._returning = False
        self._air_for = 0.0
        self._descending = False
        self.n_descents = 0
        self.n_blocked = 0
        self.n_lifts = 0
        self.n_wall_lifts = 0
        self.n_returns = 0

    def reset(self, rng: np.random.Generator) -> None:
        super().reset(rng)
        self._clear_episode()
        from blindsearch.models import DirectionConsistentGMR, PlainGMR

        if self.plain:
            self._policy = PlainGMR(self.model)
        else:
            self._policy = DirectionConsistentGMR(self.model, rng=rng,
                                                  temperature=self.temperature,
                                                  **self.gmr_params)

    def advance(self, dt: float) -> None:
        """Tell the controller that ``dt`` seconds passed (the loop calls it each period)."""
        self._t += dt

    def notify_blocked(self, seconds: float) -> None:
        """The loop reports for how long the tip has been held back without contact (its
        measured motion under a fifth of the commanded speed, no contact force): the arm's
        reach, not a solid. After ``blocked_after`` seconds the policy's direction is one
        the arm cannot follow; the controller then goes straight for the goal from x̂ for
        ``blocked_hold`` seconds (``mode`` "blocked") and hands back to the policy.
        ``blocked_after = 0`` disables this."""
        if (self.blocked_after > 0 and seconds >= self.blocked_after
                and self._t >= self._fallback_until):
            self._fallback_until = self._t + self.blocked_hold
            self.n_blocked += 1

    def notify_pressed(self, seconds: float) -> None:
        """The loop reports for how long the tip has been pushed sideways against a solid
        without moving (under a fifth of the commanded speed, a contact force, a command
        within 60 degrees of horizontal). The policy knows (x̂, U), not the touch, so
        a tip that slid a few millimetres below the table's top edge and is told to go
        on along it (into the side face) would push there until the time runs out. After
        ``lift_after`` seconds it lifts straight up for ``lift_hold`` seconds (``mode``
        "lift"), as a person would lift a finger over a ledge, then hands back."""
        if (self.lift_after > 0 and self.lift_hold > 0 and seconds >= self.lift_after
                and self._t >= self._lift_until):
            self._lift_until = self._t + self.lift_hold
            self._lift_dir = np.array([0.0, 0.0, 1.0])
            self.n_lifts += 1

    def notify_wall(self, seconds: float, normal: np.ndarray | None) -> None:
        """The loop reports for how long the tip has been against a side face of a solid
        (the contact force within 60 degrees of horizontal) and the face's outward
        horizontal normal (the direction it pushes the tip). The tip is then beside the
        table and below its top edge, a place the demonstrations never show: the synthetic
        world rolls a hand pushed against a side face over the rim (docs/synth.md), and
        a person lifts a finger up and over a ledge. Here the policy, which sees only
        (x̂, U), can slide the tip to and fro along the face under the rim until the
        time runs out (15 of 17 failures of one fit, docs/control.md). After
        ``wall_after`` seconds the controller lifts for ``lift_hold`` seconds, up and
        towards the face (``mode`` "lift"), then hands back."""
        if (self.wall_after > 0 and self.lift_hold > 0 and normal is not None
                and seconds >= self.wall_after and self._t >= self._lift_until):
            n = np.asarray(normal, dtype=float)
            d = np.array([-self.over_rim * n[0], -self.over_rim * n[1], 1.0])
            self._lift_until = self._t + self.lift_hold
            self._lift_dir = d / np.linalg.norm(d)
            self.n_lifts += 1
            self.n_wall_lifts += 1

    def notify_air(self, seconds: float) -> None:
        """The loop reports for how long nothing has been felt (the sensation says air and
        there is no contact force). Over the table the demonstrations never hover: in the
        air they go down until they touch (docs/synth.md, ``descend``). A learned field can
        hold a limit cycle a few centimetres above the top (3 of 8 failures of one fit,
        docs/control.md); after ``air_after`` seconds with x̂ over the footprint and above
        the top the controller goes straight down (``mode`` "descend") until something is
        felt."""
        self._air_for = float(seconds)

    def _off_footprint(self, x_hat: np.ndarray, margin: float) -> bool:
        """x̂ more than ``margin`` beyond the table's footprint (in x or y)."""
        t = self.scene.table
        return bool(np.any((x_hat[:2] < t.lo[:2] - margin) | (x_hat[:2] > t.hi[:2] + margin)))

    def _beside_and_low(self, x_hat: np.ndarray, margin: float, below: float) -> bool:
        """x̂ more than ``margin`` beyond the table's footprint and more than ``below``
        under its top: nothing there to find, and the demonstrations never went there."""
        return self._off_footprint(x_hat, margin) and x_hat[2] < self.scene.table_top - below

    def _over_top(self, x_hat: np.ndarray) -> bool:
        """x̂ over the table's footprint and above its top (where the air guard acts)."""
        return x_hat[2] > self.scene.table_top and not self._off_footprint(x_hat, 0.0)

    def _guard(self, summary: Any) -> np.ndarray | None:
        """The direction of an active fallback (blocked, lift, return), or None.

        The return guard starts when x̂ is ``return_margin`` beyond the footprint and
        ``return_below`` under the top and holds until x̂ is over the footprint or above
        the top (hysteresis: with one threshold a belief wandering along it switched the
        guard on and off up to 181 times a run). Heading for the goal from there moves
        the tip inwards onto the side face (felt; then the lift guard takes it over the
        top edge) rather than down beside the table to the workspace floor, where no touch
        is felt and the belief was lost in 4 of 7 failed WAM runs (docs/control.md)."""
        x_hat = np.asarray(summary.x_hat, dtype=float)
        if self._t < self._lift_until:
            self.mode = "lift"
            return self._lift_dir.copy()
        if self._t < self._fallback_until:
            self.mode = "blocked"
            return self.fallback_target - x_hat
        if self.air_after > 0 and self._air_for >= self.air_after and self._over_top(x_hat):
            if not self._descending:
                self.n_descents += 1
            self._descending = True
            self.mode = "descend"
            return np.array([0.0, 0.0, -1.0])
        self._descending = False
        if self.return_below is None:
            low = False
        elif self._returning:
            low = self._beside_and_low(x_hat, 0.0, 0.0)
        else:
            low = self._beside_and_low(x_hat, self.return_margin, self.return_below)
        if low and not self._returning:
            self.n_returns += 1
        self._returning = low
        if low:
            self.mode = "return"
            return self.goal - x_hat
        return None

    def raw_u(self, summary: Any) -> float:
        return float(getattr(summary, self.u_feature))

    def scaled_u(self, summary: Any) -> float:
        return float(self.model.scale_u(self.raw_u(summary)))

    def direction(self, summary: Any, heading: np.ndarray, belief: Any = None) -> np.ndarray:
        if self._policy is None:
            raise RuntimeError("call reset(rng) before the first step")
        g = self._guard(summary)
        if g is not None:
            self.last_weights = None
            self.n_switches = self._switch_base + int(getattr(self._policy, "n_switches", 0))
            return g
        self.mode = self.name
        raw = self.raw_u(summary)
        if self.u_floor is not None:
            lo, hi = self.model.u_bounds
            raw = max(raw, lo + self.u_floor * (hi - lo))
        d = self._policy.direction(np.asarray(summary.x_hat, dtype=float) + self.frame_offset,
                                   raw, heading)
        self.last_weights = getattr(self._policy, "last_weights", None)
        self.n_switches = self._switch_base + int(getattr(self._policy, "n_switches", 0))
        return d

    def config(self) -> dict[str, Any]:
        return {**super().config(), "temperature": self.temperature,
                "u_feature": self.u_feature, "gmr_params": self.gmr_params,
                "blocked_after": self.blocked_after, "blocked_hold": self.blocked_hold,
                "lift_after": self.lift_after, "lift_hold": self.lift_hold,
                "wall_after": self.wall_after, "over_rim": self.over_rim,
                "air_after": self.air_after, "fallback_on_top": self.fallback_on_top,
                "return_below": self.return_below, "return_margin": self.return_margin,
                "u_floor": self.u_floor,
                "frame_offset": self.frame_offset.tolist()}


class HybridController(GMRController):
    """The learned policy until localised, then greedy (the paper's hybrid).

    Switches to greedy when the policy's rescaled U (``model.scale_u``, in [0, 1]) drops
    below ``threshold`` (the authors' 0.062), and back to the policy when it rises above
    ``threshold + hysteresis`` (a false belief discovered: U grows again). Each hand-over
    counts as a mode switch.
    """

    name = "hybrid"

    def __init__(self, model: Any, scene: Scene, speed: SpeedLaw | None = None,
                 threshold: float = 0.062, hysteresis: float = 0.05, temperature: float = 1.0,
                 gmr_params: dict[str, Any] | None = None, blocked_after: float = 1.0,
                 blocked_hold: float = 10.0, frame_offset: Any = (0.0, 0.0, 0.0),
                 **guards: Any) -> None:
        super().__init__(model, scene, speed, plain=False, temperature=temperature,
                         gmr_params=gmr_params, blocked_after=blocked_after,
                         blocked_hold=blocked_hold, frame_offset=frame_offset, **guards)
        self.name = "hybrid"
        self.threshold = float(threshold)
        self.hysteresis = float(hysteresis)
        self._greedy = False
        self._handovers = 0

    def reset(self, rng: np.random.Generator) -> None:
        super().reset(rng)
        self._greedy = False
        self._handovers = 0
        self._switch_base = 0

    def direction(self, summary: Any, heading: np.ndarray, belief: Any = None) -> np.ndarray:
        u = self.scaled_u(summary)
        if not self._greedy and u < self.threshold:
            self._greedy, self._handovers = True, self._handovers + 1
        elif self._greedy and u > self.threshold + self.hysteresis:
            self._greedy, self._handovers = False, self._handovers + 1
            # a fresh strategy for the new search; keep the switches counted so far
            self._switch_base += int(getattr(self._policy, "n_switches", 0))
            self._policy.reset()
        if self._greedy:
            self.mode = "greedy"
            self.last_weights = None
            self.n_switches = (self._handovers + self._switch_base
                               + int(getattr(self._policy, "n_switches", 0)))
            return self.goal - np.asarray(summary.x_hat, dtype=float)
        d = super().direction(summary, heading, belief)
        if self.mode == "hybrid":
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


def slide_points(p: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Vectorised one-contact slide of many points ``p`` (N, 3) by ``d`` (3,) or (N, 3).

    A point that would end inside a box is put back on the face it entered through (the
    axis whose slab it entered last) and keeps the tangential part of the motion: the
    same physics as :func:`blindsearch.control.kinematic.sweep`, cut to one contact, good
    enough to predict where a hypothesis would be after a short move.
    """
    end = p + d
    d = np.broadcast_to(d, p.shape)
    for b in range(lo.shape[0]):
        inside = np.all((end > lo[b]) & (end < hi[b]), axis=1)
        if not inside.any():
            continue
        ps, ds, es = p[inside], d[inside], end[inside]
        with np.errstate(divide="ignore", invalid="ignore"):
            t_lo = (lo[b] - ps) / ds
            t_hi = (hi[b] - ps) / ds
        t_in = np.where(ds > 0, t_lo, np.where(ds < 0, t_hi, -np.inf))
        # start outside along an axis -> that slab was entered at t_in; start inside the
        # slab -> it never constrains the entry.
        outside = (ps <= lo[b]) | (ps >= hi[b])
        t_in = np.where(outside, t_in, -np.inf)
        axis = np.argmax(t_in, axis=1)
        face = np.where(ds[np.arange(len(ps)), axis] > 0, lo[b, axis], hi[b, axis])
        es[np.arange(len(ps)), axis] = face
        end[inside] = es
    return end


def jsd_likelihood(real: np.ndarray, virtual: np.ndarray, floor: float = 1e-3) -> np.ndarray:
    """``1 - JSD(real || virtual)`` (base-2 logs, in [0, 1]), floored; broadcasts over rows."""
    def _xlogx(a: np.ndarray) -> np.ndarray:
        return np.where(a > 0, a * np.log2(np.where(a > 0, a, 1.0)), 0.0)

    m = 0.5 * (real + virtual)
    jsd = 0.5 * (_xlogx(real).sum(-1) + _xlogx(virtual).sum(-1)) - _xlogx(m).sum(-1)
    return np.maximum(1.0 - jsd, floor)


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
        self._plan_t = -np.inf
        self._t = 0.0
        self._held: np.ndarray | None = None
        self.last_scores: np.ndarray | None = None

    def reset(self, rng: np.random.Generator) -> None:
        super().reset(rng)
        self._plan_t = -np.inf
        self._t = 0.0
        self._held = None
        self.last_scores = None

    def advance(self, dt: float) -> None:
        """Tell the planner that ``dt`` seconds passed (the loop calls it each period)."""
        self._t += dt

    # -- belief samples
    def _draw(self, summary: Any, belief: Any) -> np.ndarray:
        n = self.n_particles
        if belief is not None:
            parts, w = belief
            w = np.asarray(w, dtype=float)
            u = (self.rng.random() + np.arange(n)) / n
            idx = np.searchsorted(np.cumsum(w), u * w.sum())
            return np.asarray(parts, dtype=float)[np.minimum(idx, len(w) - 1)]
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
        for a, d in enumerate(dirs):
            # sensations along the move, at n_obs points: (n_obs, n, 4)
            steps = [slide_points(pts, f * self.step * d, self._lo, self._hi) for f in fracs]
            steps = [np.clip(s, self.scene.workspace.lo, self.scene.workspace.hi) for s in steps]
            moved = steps[-1]
            virt = np.stack([self.scene.sensation(s) for s in steps])
            h_prior = float(voxel_entropy(moved, w, self.voxel))
            hyp = self.rng.choice(n, size=min(self.n_hypotheses, n), replace=True, p=w)
            # log-likelihood of each hypothesis's sensation sequence at every particle
            ll = np.zeros((len(hyp), n))
            for o in range(self.n_obs):
                ll += np.log(jsd_likelihood(virt[o][hyp][:, None, :], virt[o][None, :, :],
                                            self.likelihood_floor))
            post = logw[None, :] + ll
            post -= post.max(axis=1, keepdims=True)
            pw = np.exp(post)
            pw /= pw.sum(axis=1, keepdims=True)
            h_post = voxel_entropy(moved, pw, self.voxel)
            gain = h_prior - float(np.mean(h_post))
            x_next = slide_points(x_hat[None], self.step * d, self._lo, self._hi)[0]
            progress = float(np.sum(w * np.linalg.norm(self.goal - moved, axis=1))) - dist0
            scores[a] = gain - self.distance_cost * progress
            if depth > 1:
                # recursive: the mean over hypotheses of the best next-ply score
                nxt = []
                for j in range(len(hyp)):
                    s, _ = self._ply(moved, np.log(np.maximum(pw[j], 1e-300)), x_next,
                                     depth - 1)
                    nxt.append(s.max())
                scores[a] += float(np.mean(nxt))
        return scores, dirs

    def direction(self, summary: Any, heading: np.ndarray, belief: Any = None) -> np.ndarray:
        self.mode = "infogain"
        if self._held is not None and self._t - self._plan_t < self.replan_period:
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
        self._plan_t = self._t
        return new

    def config(self) -> dict[str, Any]:
        return {**super().config(), "step": self.step, "n_obs": self.n_obs,
                "n_particles": self.n_particles, "n_hypotheses": self.n_hypotheses,
                "distance_cost": self.distance_cost, "voxel": self.voxel,
                "plies": self.plies, "replan_period": self.replan_period,
                "n_azimuth": self.n_azimuth, "likelihood_floor": self.likelihood_floor}


# ---------------------------------------------------------------------------- factory
def make_controller(name: str, model: Any = None, scene: Scene | None = None,
                    **params: Any) -> Controller:
    """Build a controller by name.

    Parameters
    ----------
    name : str
        One of :data:`CONTROLLER_NAMES`.
    model : PolicyModel, optional
        The learned policy (needed by ``gmr``, ``gmr-plain`` and ``hybrid``).
    scene : Scene, optional
        The map (default :meth:`Scene.default`).
    **params
        ``kp``, ``beta_min``, ``beta_max`` (the speed law) and the controller's own
        keyword arguments (``temperature``, ``threshold``, ``step``, ...).
    """
    from blindsearch.errors import BadInput

    scene = scene or Scene.default()
    speed_keys = {"kp", "beta_min", "beta_max"}
    speed = SpeedLaw(**{k: float(params.pop(k)) for k in list(params) if k in speed_keys})
    if name not in CONTROLLER_NAMES:
        raise BadInput(f"unknown controller '{name}' (known: {', '.join(CONTROLLER_NAMES)})")
    if name in NEEDS_MODEL and model is None:
        raise BadInput(f"controller '{name}' needs a policy model")
    try:
        if name == "greedy":
            return GreedyController(scene, speed, **params)
        if name == "infogain":
            return InfoGainController(scene, speed, **params)
        if name == "hybrid":
            return HybridController(model, scene, speed, **params)
        return GMRController(model, scene, speed, plain=(name == "gmr-plain"), **params)
    except TypeError as e:
        raise BadInput(f"bad parameter for controller '{name}': {e}") from None
