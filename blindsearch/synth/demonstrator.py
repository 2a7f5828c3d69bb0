"""A simulated blind demonstrator: acts on its own belief, never on the true position.

The demonstrator is a function of its observation stream. :meth:`Demonstrator.act` takes
one :class:`~blindsearch.synth.world.Observation` (touch sensation, sensed displacement,
goal felt) and returns the commanded hand velocity and a strategy label; it has no access
to the world, so the true position can only influence it through what it senses (tested:
perturbing the true position in a way that leaves every sensation and odometry reading
identical leaves every action identical).

**Every action is a function of the belief** (x̂ and its confidence) plus a small memory
of past belief events (which corner it paused at, whether it has been localised), never of
the raw touch signal: the learned policy later sees only (x̂, U), and a demonstrator that
holds an edge by feel or climbs when blocked teaches behaviour the policy cannot reproduce
(``shared/reference/lessons.md``). An edge is followed by steering the *believed*
position along the map's rim; when the true hand drifts off the edge, the sensation moves
the belief, and the belief moves the hand back.

Strategies (per-step labels, :data:`STRATEGIES`):

``descend``
    Believed in the air: head for a landing point on the table top below (or, from beside
    the table, inside) the believed position.
``seek_edge``
    Believed on the bare surface and not localised: go straight to the nearest rim.
``follow_edge_cw`` / ``follow_edge_ccw``
    Believed on an edge: move along the rim (clockwise or counter-clockwise seen from
    above), aiming ``rim_inset`` inside it, stopping at the next corner. The direction
    is the shorter way round to the goal *as believed*; within ``turn_margin`` of a tie
    the subject's preferred turn wins.
``corner_pause``
    x̂ reached a corner: stay still for ``corner_pause`` seconds, so the belief collapses
    before turning (without these pauses a learned policy overshoots corners).
``recheck``
    After some corner pauses: go back along the edge a few cm and return to the corner.
``hesitate``
    A short stop, at random (rate ``hesitate_rate`` per second on the table).
``to_goal``
    Risk-prone and localised (confidence >= ``confidence``), or believed within
    ``leave_distance`` of the goal with confidence >= ``confidence_near``: straight to the
    believed goal.
``recover``
    The belief says the hand is off the table (slid over the rim, overshot a corner, or
    below the top beside the table): straight up while believed below the top beside
    the table, then over the rim and onto it; out from under the table first when
    believed under it. (``descend`` from beside the table likewise approaches above
    the top's height and only goes down once believed over the table.) A straight shot
    to the goal that ran far past where the goal should have been makes the
    demonstrator re-localise on an edge, risk-averse for the rest of the trial.

Being blocked in the air (pushing, no sensed motion: the arm's reach) is not a reflex
either: it is an observation, "I am at the limit of my reach in that direction", that
moves the belief to that limit (:meth:`~blindsearch.synth.belief.OwnBelief.at_reach_limit`); the
next actions follow from the new belief.

Speed varies per subject, per trial (the style) and slowly within a trial (an
Ornstein-Uhlenbeck factor); a small white tremor is added to every command.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np

from blindsearch.scene import Box, Scene
from blindsearch.synth.belief import OwnBelief, OwnBeliefState
from blindsearch.synth.world import Observation, OdometryNoise

STRATEGIES: tuple[str, ...] = (
    "descend", "seek_edge", "follow_edge_cw", "follow_edge_ccw", "corner_pause", "recheck",
    "hesitate", "to_goal", "recover",
)
"""Per-step strategy labels, in a fixed order (for counts and plots)."""


@dataclass(frozen=True)
class Style:
    """How one demonstrator searches in one trial (a subject's parameters, varied per trial).

    Speeds are m/s, times s, distances m.
    """

    risk: str = "averse"               # "averse": edges to near the goal; "prone": cut across
    turn: str = "ccw"                  # preferred edge-following turn when routes tie
    turn_margin: float = 0.15          # route-length difference within which ``turn`` wins
    speed_air: float = 0.10
    speed_surface: float = 0.08
    speed_edge: float = 0.07
    speed_goal: float = 0.08
    speed_jitter: float = 0.15         # std of the slow relative speed fluctuation
    speed_tau: float = 1.0             # its correlation time
    tremor: float = 0.002              # std of the white velocity tremor, m/s
    press: float = 0.005               # light downward push while believed on the table
    corner_pause: float = 0.6          # pause at a corner before turning
    hesitate_rate: float = 0.05        # random stops per second on the table
    hesitate_time: float = 0.4
    recheck_prob: float = 0.15         # chance of going back to re-check a corner
    recheck_distance: float = 0.04
    confidence: float = 0.7            # belief mass near x̂ that counts as "localised"
    confidence_radius: float = 0.05    # ... within this radius
    confidence_near: float = 0.4       # confidence enough to leave the edge near the goal
    prone_confidence_factor: float = 0.85  # risk-prone: feels localised sooner
    leave_distance: float = 0.11       # risk-averse: leave the edge this close to the goal
    rim_inset: float = 0.003           # aim this far inside the rim when following it
    landing_inset: float = 0.10        # aim this far inside the rim when landing
    lookahead: float = 0.03            # along-rim look-ahead of edge following
    corner_radius: float = 0.02        # x̂ this close to a corner (both axes) = at it ...
    corner_zone: float = 0.015         # ... and this much belief mass within this of it
    corner_belief: float = 0.2
    corner_overshoot: float = 0.01     # aim this far past an unvisited corner
    edge_band: float = 0.025           # x̂ this close to a rim = on the edge
    belief_particles: int = 300
    belief_noise: float = 0.002        # its filter's motion noise per step
    prior_margin: float = 0.02         # its prior = the start volume grown by this
    odometry: OdometryNoise = field(default_factory=OdometryNoise)

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)


@dataclass(frozen=True)
class Action:
    """One decision: commanded velocity (m/s), strategy label, the belief it acted on."""

    velocity: np.ndarray
    strategy: str
    x_hat: np.ndarray
    confidence: float
    spread: float
    corner_mass: float = 0.0


# ---------------------------------------------------------------------- table geometry
class _Rim:
    """The table top's rectangle as a closed counter-clockwise path (seen from above).

    Corners ``c0 = (x0, y0)``, ``c1 = (x1, y0)``, ``c2 = (x1, y1)``, ``c3 = (x0, y1)``;
    side ``k`` runs from ``c_k`` to ``c_{k+1}``; ``s`` is arc length from ``c0``.
    """

    def __init__(self, table: Box):
        lo, hi = table.lo, table.hi
        self.x0, self.y0, self.x1, self.y1 = lo[0], lo[1], hi[0], hi[1]
        self.top = float(hi[2])
        self.corners = np.array([[self.x0, self.y0], [self.x1, self.y0],
                                 [self.x1, self.y1], [self.x0, self.y1]])
        lengths = np.array([self.x1 - self.x0, self.y1 - self.y0,
                            self.x1 - self.x0, self.y1 - self.y0])
        self.s_corner = np.concatenate([[0.0], np.cumsum(lengths)])  # s of c0..c3, c0 again
        self.perimeter = float(self.s_corner[-1])

    def inward(self, xy: np.ndarray) -> np.ndarray:
        """Distances inward from the four sides (right y0, back x1, left y1, front x0)."""
        x, y = xy
        return np.array([y - self.y0, self.x1 - x, self.y1 - y, x - self.x0])

    def project(self, xy: np.ndarray) -> float:
        """Arc length of the rim point nearest ``xy``."""
        x = float(np.clip(xy[0], self.x0, self.x1))
        y = float(np.clip(xy[1], self.y0, self.y1))
        d = self.inward(np.array([x, y]))
        k = int(np.argmin(d))
        offs = (x - self.x0, y - self.y0, self.x1 - x, self.y1 - y)[k]
        return float(self.s_corner[k] + offs)

    def point(self, s: float, inset: float = 0.0) -> np.ndarray:
        """The rim point at arc length ``s`` (wrapped), moved ``inset`` inside."""
        s = s % self.perimeter
        k = min(int(np.searchsorted(self.s_corner, s, side="right")) - 1, 3)
        a = self.corners[k]
        b = self.corners[(k + 1) % 4]
        t = (s - self.s_corner[k]) / (self.s_corner[k + 1] - self.s_corner[k])
        p = a + t * (b - a)
        return np.array([np.clip(p[0], self.x0 + inset, self.x1 - inset),
                         np.clip(p[1], self.y0 + inset, self.y1 - inset)])

    def along(self, s_from: float, s_to: float, direction: int) -> float:
        """Arc distance from ``s_from`` to ``s_to`` going ``direction`` (+1 ccw, -1 cw)."""
        return float((direction * (s_to - s_from)) % self.perimeter)

    def next_corner(self, s: float, direction: int) -> int:
        """Index of the first corner strictly ahead of ``s`` going ``direction``."""
        dists = [self.along(s, self.s_corner[k], direction) for k in range(4)]
        dists = [d if d > 1e-9 else self.perimeter for d in dists]
        return int(np.argmin(dists))


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-12 else np.zeros_like(v)


class Demonstrator:
    """A blind demonstrator acting on its own belief (see the module docstring).

    Parameters
    ----------
    scene : Scene
        The map it knows.
    style : Style
        Its parameters for this trial.
    start_volume : Box
        Where it believes it may have started (its prior is this box grown by
        ``style.prior_margin``).
    rng : numpy.random.Generator
        All of its randomness (filter, tremor, hesitations, choices).
    dt : float
        Control period (s).
    belief_backend : str
        ``"filter"`` (cheap summary, default) or ``"tracker"`` (see
        :class:`blindsearch.synth.belief.OwnBelief`).
    """

    def __init__(self, scene: Scene, style: Style, start_volume: Box,
                 rng: np.random.Generator, dt: float, belief_backend: str = "filter"):
        self.scene = scene
        self.style = style
        self.dt = float(dt)
        self.rng = rng
        m = style.prior_margin
        prior = Box.from_bounds(np.maximum(start_volume.lo - m, scene.workspace.lo),
                                np.minimum(start_volume.hi + m, scene.workspace.hi))
        self.belief = OwnBelief(scene, prior, rng, n_particles=style.belief_particles,
                                motion_noise=style.belief_noise, backend=belief_backend,
                                confidence_radius=style.confidence_radius)
        self.rim = _Rim(scene.table)
        self.goal = scene.goal_center.copy()
        gs = self.rim.project(self.goal[:2])
        self.s_goal = gs
        # Memory: belief events only.
        self._started = False
        self._localised = False
        self._corner_seen = False
        self._force_averse = False
        self._direction = 0           # current edge-following direction (+1 ccw, -1 cw)
        self._done_corner = -1        # corner already paused at in this visit
        self._pause_left = 0
        self._hesitate_left = 0
        self._recheck_left = 0
        self._recheck_corner = -1
        self._recheck_back = 0
        self._goal_budget = np.inf    # distance allowed for a straight shot
        self._goal_travel = 0.0
        self._speed_factor = 0.0      # OU state (relative speed deviation)
        self._last_cmd = np.zeros(3)
        self._cm = np.zeros(4)
        self._blocked_steps = 0
        self.n_blocked = 0
        self.n_steps = 0

    # ------------------------------------------------------------------ decisions
    def act(self, obs: Observation) -> Action:
        """Take one observation, update the belief, decide the next velocity."""
        if not self._started:
            b = self.belief.update_only(obs.sensation)
            self._started = True
        else:
            b = self.belief.step(obs.odometry, obs.sensation, obs.touched)
        self.n_steps += 1
        if obs.touched:
            return Action(np.zeros(3), "to_goal", b.x_hat, b.confidence, b.spread)
        b = self._track_blocked(obs, b)
        self._cm = self._corner_mass()
        label, v = self._decide(b)
        st = self.style
        # Slow speed fluctuation (OU, unit variance scaled by speed_jitter) and tremor.
        a = np.exp(-self.dt / st.speed_tau)
        self._speed_factor = a * self._speed_factor + np.sqrt(1 - a * a) * self.rng.normal()
        v = v * float(np.clip(1.0 + st.speed_jitter * self._speed_factor, 0.5, 1.5))
        v = v + self.rng.normal(0.0, st.tremor, 3)
        self._last_cmd = v
        return Action(v, label, b.x_hat, b.confidence, b.spread, float(self._cm.max()))

    def _decide(self, b: OwnBeliefState) -> tuple[str, np.ndarray]:
        st, rim = self.style, self.rim
        x = b.x_hat
        top = rim.top
        inward = rim.inward(x[:2])
        min_in = float(inward.min())
        over_table = min_in > -0.005
        # Localisation with hysteresis: a clear drop of confidence means lost again.
        # A corner is where a careful searcher becomes sure: "localised" needs one, unless
        # the searcher is risk-prone (then a confident belief is enough; a shot that fails
        # turns it careful for the rest of the trial).
        prone = st.risk == "prone" and not self._force_averse
        need = st.confidence * (st.prone_confidence_factor if prone else 1.0)
        if b.confidence >= need and (self._corner_seen or prone):
            self._localised = True
        elif b.confidence < 0.5 * st.confidence:
            self._localised = False

        if self._pause_left > 0:
            self._pause_left -= 1
            return "corner_pause", np.zeros(3)
        if self._hesitate_left > 0:
            self._hesitate_left -= 1
            return "hesitate", np.zeros(3)

        # Off the table by belief: below the top (slid down a side), or beyond the rim.
        if x[2] < top - 0.015 and over_table:
            # Believed under the table: out from under it first (towards the nearest
            # side), never up into its underside.
            k = int(np.argmin(inward))
            normal = np.array([[0, -1], [1, 0], [0, 1], [-1, 0]][k], dtype=float)
            return "recover", np.array([*(normal * st.speed_surface), 0.0])
        if x[2] < top - 0.015 or (not over_table and x[2] < top + 0.02):
            target = np.array([*np.clip(x[:2], [rim.x0 + 0.01, rim.y0 + 0.01],
                                        [rim.x1 - 0.01, rim.y1 - 0.01]), top + 0.015])
            v = _unit(target - x) * st.speed_surface
            if x[2] < top + 0.005:  # straight up first: the side of the table is in the way
                v = np.array([0.0, 0.0, st.speed_surface])
            return "recover", v
        # In the air by belief: land on the table. From beside it, approach above the
        # top's height first, then go down once above the table (people reach over the
        # table and then lower the hand; a diagonal descent from beside it passes the
        # rim below the top when the belief is a little off).
        if x[2] > top + 0.015:
            land = np.clip(x[:2], [rim.x0 + st.landing_inset, rim.y0 + st.landing_inset],
                           [rim.x1 - st.landing_inset, rim.y1 - st.landing_inset])
            z_to = top - 0.01 if over_table else max(top + 0.04, x[2] - 0.03)
            target = np.array([*land, z_to])
            return "descend", _unit(target - x) * st.speed_air

        # A light push down, firmer when believed above the top. Never a lift here: a
        # believed height below the top is mostly the belief leaking down the table's
        # sides, and lifting on it would take the hand off the table (lifting is the
        # "recover" branch's, once the belief is clearly below the top).
        press = np.array([0.0, 0.0, float(np.clip(-st.press - 3.0 * max(x[2] - top, 0.0),
                                                  -0.03, 0.0))])
        s_here = rim.project(x[:2])
        d_goal = float(np.linalg.norm(np.maximum(np.abs(x - self.goal) - self.scene.goal.half, 0)))

        # A straight shot that went far past the goal: the belief was wrong.
        if self._goal_travel > self._goal_budget:
            self._goal_budget = np.inf
            self._goal_travel = 0.0
            self._localised = False
            self._corner_seen = False
            self._force_averse = True
        risk = "averse" if self._force_averse else st.risk
        near_goal = (d_goal < st.leave_distance and b.confidence >= st.confidence_near
                     and self._corner_seen)
        if (self._localised and risk == "prone") or near_goal:
            if not np.isfinite(self._goal_budget):
                self._goal_budget = 1.5 * d_goal + 0.05
                self._goal_travel = 0.0
            speed = st.speed_goal * float(np.clip(d_goal / 0.08, 0.5, 1.0))
            self._goal_travel += speed * self.dt
            target = np.array([self.goal[0], self.goal[1], top + 0.005])
            v = _unit(target - x) * speed
            return "to_goal", np.array([v[0], v[1], 0.0]) + press
        self._goal_budget = np.inf
        self._goal_travel = 0.0

        # Random hesitation on the table.
        if self.rng.random() < st.hesitate_rate * self.dt:
            self._hesitate_left = max(0, int(round(st.hesitate_time / self.dt)) - 1)
            return "hesitate", np.zeros(3)

        # Corners: pause once per visit, when the belief says "at this corner" (mass of
        # the belief within corner_zone of it). Particles at a corner die while no corner
        # is felt, so this only happens once the corner has really been touched.
        cm = self._cm
        dist_c = np.max(np.abs(x[:2][None] - rim.corners), axis=1)
        if self._done_corner >= 0 and dist_c[self._done_corner] > 0.06:
            self._done_corner = -1
        c = int(np.argmax(cm))
        if cm[c] >= st.corner_belief and dist_c[c] < st.corner_radius and c != self._done_corner:
            self._done_corner = c
            self._corner_seen = True
            self._direction = 0  # choose again after the pause, once localised
            self._recheck_corner = -1
            self._pause_left = max(0, int(round(st.corner_pause / self.dt)) - 1)
            if self.rng.random() < st.recheck_prob:
                self._recheck_corner = c
                self._recheck_back = int(round(st.recheck_distance / (st.speed_edge * self.dt)))
            return "corner_pause", np.zeros(3)

        # Re-check a corner: back along the edge, then return to it.
        if self._recheck_corner >= 0:
            c = self._recheck_corner
            if self._recheck_back > 0:
                self._recheck_back -= 1
                if self._direction == 0:
                    self._direction = self._choose_direction(s_here)
                target = rim.point(rim.s_corner[c] - self._direction * st.recheck_distance,
                                   st.rim_inset)
            else:
                target = self._corner_target(c, -self._direction or 1)
                if dist_c[c] < st.corner_radius and cm[c] >= st.corner_belief:
                    self._recheck_corner = -1
            if self._recheck_corner >= 0:
                v = _unit(target - x[:2]) * st.speed_edge
                return "recheck", np.array([v[0], v[1], 0.0]) + press

        # On an edge: follow it; towards a corner not yet visited, aim a little past it
        # until the belief says the corner is felt.
        if min_in < st.edge_band:
            if self._direction == 0:
                self._direction = self._choose_direction(s_here)
            d = self._direction
            nc = rim.next_corner(s_here, d)
            speed = st.speed_edge
            to_corner = rim.along(s_here, rim.s_corner[nc], d)
            if nc != self._done_corner and to_corner < st.lookahead:
                target = self._corner_target(nc, d)
                # Slow down where the belief expects the corner, to feel it.
                speed *= float(np.clip(to_corner / st.lookahead, 0.5, 1.0))
            else:
                target = rim.point(s_here + d * st.lookahead, st.rim_inset)
            v = _unit(target - x[:2]) * speed
            label = "follow_edge_ccw" if d > 0 else "follow_edge_cw"
            return label, np.array([v[0], v[1], 0.0]) + press

        # On the bare surface: go to the nearest rim (keeping the edge direction chosen, so
        # that a short excursion off the edge does not flip it).
        k = int(np.argmin(inward))
        normal = np.array([[0, -1], [1, 0], [0, 1], [-1, 0]][k], dtype=float)
        v = normal * st.speed_surface
        return "seek_edge", np.array([v[0], v[1], 0.0]) + press

    def _track_blocked(self, obs: Observation, b: OwnBeliefState) -> OwnBeliefState:
        """Count steps where a clear push in the air produced almost no sensed motion; after
        half a second of it, weigh the belief by "at the reach limit"; the belief state."""
        want = float(np.linalg.norm(self._last_cmd)) * self.dt
        got = float(np.linalg.norm(obs.odometry))
        if obs.sensation[3] > 0.5 and want > 0.003 and got < 0.2 * want:
            self._blocked_steps += 1
        else:
            self._blocked_steps = 0
        if self._blocked_steps >= max(2, int(round(0.5 / self.dt))):
            # The arm's reach, felt as no motion while pushing: the demonstrator concludes
            # it is at the limit of its reach in that direction. This goes into the belief
            # (never straight into an action: the policy only sees the belief).
            self._blocked_steps = 0
            b = self.belief.at_reach_limit(self._last_cmd)
            self.n_blocked += 1
        return b

    def _corner_mass(self) -> np.ndarray:
        """(4,) belief mass near each table corner (within ``corner_zone``, at table height)."""
        x = self.belief.particles
        w = self.belief.weights
        zone = self.style.corner_zone
        top_ok = np.abs(x[:, 2] - self.rim.top) < 0.015
        near = np.all(np.abs(x[None, :, :2] - self.rim.corners[:, None]) < zone, axis=2)
        return (near & top_ok[None]).astype(float) @ w

    def _corner_target(self, k: int, direction: int) -> np.ndarray:
        """A point ``corner_overshoot`` past corner ``k`` along the travel direction, on the
        side being followed (``rim_inset`` inside it)."""
        rim, st = self.rim, self.style
        s_c = rim.s_corner[k]
        behind = rim.point(s_c - direction * 0.05)
        tangent = _unit(rim.corners[k] - behind)
        p = rim.corners[k] + tangent * st.corner_overshoot
        # Move inward across the side (perpendicular to the tangent) by rim_inset.
        normal_in = np.array([-tangent[1], tangent[0]]) * direction
        return p + normal_in * st.rim_inset

    def _choose_direction(self, s_here: float) -> int:
        """Which way to follow the rim.

        Localised, or risk-averse: the shorter way round to the goal's rim point. A
        risk-prone searcher not yet localised seeks the nearest corner instead (it only
        needs to localise, then it cuts across). Within ``turn_margin`` of a tie: the
        subject's preferred turn.
        """
        rim, st = self.rim, self.style
        if st.risk == "prone" and not self._force_averse and not self._localised:
            ccw = rim.along(s_here, rim.s_corner[rim.next_corner(s_here, +1)], +1)
            cw = rim.along(s_here, rim.s_corner[rim.next_corner(s_here, -1)], -1)
        else:
            ccw = rim.along(s_here, self.s_goal, +1)
            cw = rim.along(s_here, self.s_goal, -1)
        pref = +1 if st.turn == "ccw" else -1
        if abs(ccw - cw) < st.turn_margin:
            return pref
        return +1 if ccw < cw else -1
