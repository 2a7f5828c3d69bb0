"""The table search as a Gymnasium environment: a POMDP with touch and odometry only.

:class:`TableSearchEnv` (registered as ``blindsearch/TableSearch-v0``) runs the same
closed loop as ``blindsearch rollout``: the same arm (the MuJoCo WAM or the point probe),
the same :class:`~blindsearch.control.stepper.Stepper`, the robot's own belief filter, the
same safety reflexes and teleports. The agent replaces the search controller: its action
is the fingertip velocity, held for ``belief_every`` control periods (one decision per
belief update, as in the rollout); an active reflex overrides it.

Observation (what a blind searcher has), a ``Dict``:

* ``sensation`` (4,): touch over (corner, edge, surface, air) at the end of the step;
* ``odometry`` (3,): the tip's measured displacement over the step (m; J(q) q̇ on the WAM);
* ``contact_force`` (1,): the contact force magnitude over the step's last control
  period (N, clipped at 100 N, ten times the WAM controller's limit).

:class:`BeliefObservation` adds the robot's belief (the belief-space MDP the paper's
policy lives in): ``x_hat`` (3,), ``U`` (1,), ``heading`` (3,, the direction-consistency
reference the rollout gives its controller) and, with ``particles=n``, ``n`` evenly
spaced particles and their weights. ``info`` always holds the true ``tip``, ``x_hat``,
``U``, ``heading``, ``time``, the executed ``command``, ``mode`` (``"agent"`` or the reflex
that acted) and the reflexes' statistics; ``env.unwrapped.belief`` is the whole
:class:`blindsearch.belief.BeliefSummary` (what a blindsearch controller acts on).

Action: a velocity (m/s), ``Box(-max_speed, max_speed, (3,))``; its norm is clipped to
``max_speed`` (0.1 m/s: the WAM's impedance controller slides within its 10 N contact
limit up to 10 cm/s, docs/wam.md).

Reward and termination, after the authors' follow-up (de Chambrier's thesis: reward on
success, a cost of time): ``goal_reward`` (100) when the fingertip touches the goal block,
minus ``time_penalty`` (1 per simulated second) every step; terminated on the block,
truncated at ``time_budget``.

Random streams: ``reset(seed=s)`` draws the start, the filter and the arm as
``run_episode(..., rng=numpy.random.default_rng(s))`` does (children 0, 1 and 3 of the
seed's ``SeedSequence``) when the start region or point is given; without one, the region
is drawn first from the start stream. Child 2, the controller's stream there, is
:meth:`TableSearchEnv.controller_rng`, for an agent that wants to reproduce a rollout
(``tests/test_env.py`` runs the learned policy through the environment and gets the
rollout's trajectory, bit for bit).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from blindsearch.belief import BeliefSummary
from blindsearch.control.arm import make_arm
from blindsearch.control.controllers import Controller, Particles, SpeedLaw
from blindsearch.control.loop import make_tracker, resolve_init, resolve_start
from blindsearch.control.reflexes import ReflexArbiter, make_reflexes
from blindsearch.control.stepper import Stepper, Teleport
from blindsearch.scene import Scene


class _Agent(Controller):
    """The agent's action as a controller: the velocity the environment was given."""

    name = "agent"

    def __init__(self, scene: Scene) -> None:
        super().__init__(scene, SpeedLaw())
        self.action = np.zeros(3)

    def velocity(self, summary: BeliefSummary, heading: np.ndarray,
                 belief: Particles | None = None) -> np.ndarray:
        self.mode = "agent"
        return self.action


class TableSearchEnv(gym.Env):
    """The blind table search (see the module docstring).

    Parameters
    ----------
    arm : {"wam", "point"}
        The simulated WAM (MuJoCo, impedance control) or the kinematic point probe.
    scene : Scene, optional
        The map (default :meth:`Scene.default`, the original experiment).
    start_region : str, optional
        Where episodes start (a region's name); default: a region drawn uniformly at
        every reset.
    start : (3,) array, optional
        A fixed start point instead (the initial belief is then the workspace).
    init : str, optional
        The initial belief: "region", "workspace" or "perfect" (as ``run_episode``).
    time_budget : float
        Simulated seconds before truncation.
    control_rate : float
        Control periods per second.
    belief_every : int
        Control periods per step: the action is held that long; the belief is updated
        once a step (2: decisions at 50 Hz, as the rollout's default).
    n_particles : int
        Particles of the robot's filter.
    reflexes : sequence, optional
        The safety reflexes around the agent (:func:`blindsearch.control.make_reflexes`
        specs; default none).
    teleport : dict or Teleport, optional
        Fault injection (``Teleport`` keywords), once per episode.
    max_speed : float
        The action's bound (m/s).
    goal_reward, time_penalty : float
        Reward on touching the block; cost per simulated second.
    """

    metadata = {"render_modes": []}
    FORCE_CAP = 100.0
    """The observed contact force is clipped here (N): ten times the WAM controller's named
    10 N limit; the probe's spring gives at most 10 N."""

    def __init__(self, arm: str = "wam", scene: Scene | None = None,
                 start_region: str | None = None, start: Any = None, init: str | None = None,
                 time_budget: float = 120.0, control_rate: float = 100.0,
                 belief_every: int = 2, n_particles: int = 1000,
                 reflexes: Any = None, teleport: dict[str, Any] | Teleport | None = None,
                 max_speed: float = 0.1, goal_reward: float = 100.0,
                 time_penalty: float = 1.0) -> None:
        self.scene = scene or Scene.default()
        if start_region is not None:
            self.scene.start_region(start_region)  # BadInput on an unknown name
        if not (time_budget > 0 and control_rate > 0 and belief_every >= 1 and max_speed > 0):
            raise ValueError("need time_budget, control_rate, max_speed > 0 and "
                             "belief_every >= 1")
        self.arm_name, self.start_region, self.start, self.init = arm, start_region, start, init
        self.time_budget, self.control_rate = float(time_budget), float(control_rate)
        self.belief_every, self.n_particles = int(belief_every), int(n_particles)
        self.reflex_spec = list(reflexes or ())
        self.teleport = Teleport(**teleport) if isinstance(teleport, dict) else teleport
        self.max_speed = float(max_speed)
        self.goal_reward, self.time_penalty = float(goal_reward), float(time_penalty)
        self._arm = make_arm(arm, self.scene, self.control_rate)
        self._agent = _Agent(self.scene)
        layer = make_reflexes(self.reflex_spec, self.scene)
        self.controller: Controller = ReflexArbiter(self._agent, layer) if layer \
            else self._agent
        ws = self.scene.workspace
        span = ws.hi - ws.lo
        self.observation_space = spaces.Dict({
            "sensation": spaces.Box(0.0, 1.0, (4,), np.float64),
            # No step moves the tip farther than the workspace is wide.
            "odometry": spaces.Box(-span, span, (3,), np.float64),
            "contact_force": spaces.Box(0.0, self.FORCE_CAP, (1,), np.float64),
        })
        self.action_space = spaces.Box(-self.max_speed, self.max_speed, (3,), np.float64)
        self.stepper: Stepper | None = None

    # ------------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        r_start, r_filter, r_ctrl, r_arm = self.np_random.spawn(4)
        self._controller_rng = r_ctrl
        where = self.start if self.start is not None else (
            self.start_region or self.scene.start_regions[
                int(r_start.integers(len(self.scene.start_regions)))].name)
        start_pos, region = resolve_start(self.scene, where, r_start)
        if self.arm_name == "point":  # the probe's odometry noise stream (unused by default)
            self._arm = make_arm("point", self.scene, self.control_rate, rng=r_arm)
        self._arm.reset(start_pos)
        init = resolve_init(self.init, start_pos, region, self.n_particles, r_start)
        tracker = make_tracker(self.scene, self.n_particles, r_filter, init, self.belief_every,
                               self.control_rate)
        self.controller.reset(np.random.default_rng(0))  # the agent draws nothing
        self._agent.action = np.zeros(3)
        self.stepper = Stepper(self._arm, tracker, self.controller, 1.0 / self.control_rate,
                               self.belief_every, teleport=self.teleport)
        self._odo = np.zeros(3)
        # Period 0 stands still and feels; the first belief update uses its touch.
        period = self.stepper.act(decide=False)
        self._odo += period.info.odometry
        self.stepper.update_belief()
        return self._observe(period), self._info(period)

    def controller_rng(self) -> np.random.Generator:
        """The stream ``run_episode`` would hand the controller for this episode's seed."""
        return self._controller_rng

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool,
                                                 dict[str, Any]]:
        if self.stepper is None:
            raise RuntimeError("call reset() before step()")
        a = np.array(action, dtype=float).reshape(3)  # a copy: the caller keeps its array
        if not np.all(np.isfinite(a)):
            raise ValueError(f"the action must be finite, got {action!r}")
        speed = float(np.linalg.norm(a))
        self._agent.action = a if speed <= self.max_speed else a * (self.max_speed / speed)
        self._odo = np.zeros(3)
        st = self.stepper
        for k in range(self.belief_every):
            period = st.act(decide=k == 0)
            self._odo += period.info.odometry
            touched = bool(period.info.goal_touched)
            out_of_time = st.t >= self.time_budget - 1e-9
            if touched or out_of_time:
                break
        if not touched:
            st.update_belief()
        reward = (self.goal_reward if touched else 0.0) - self.time_penalty * (
            k + 1) / self.control_rate
        truncated = out_of_time and not touched
        return self._observe(period), reward, touched, truncated, self._info(period)

    # ------------------------------------------------------------------ observations
    def _observe(self, period: Any) -> dict[str, np.ndarray]:
        info = period.info
        return {"sensation": np.asarray(info.sensation, dtype=np.float64).copy(),
                "odometry": self._odo.copy(),
                "contact_force": np.array([min(float(info.contact_force), self.FORCE_CAP)])}

    def _info(self, period: Any) -> dict[str, Any]:
        st = self.stepper
        return {"tip": self._arm.tip_position(), "time": st.t,  # after a teleport, too
                "x_hat": np.asarray(st.summary.x_hat, dtype=float).copy(),
                "U": float(st.summary.U), "heading": st.heading_estimate,
                "command": np.asarray(period.command, dtype=float).copy(),
                "mode": self.controller.mode, "teleported": st.teleported_at is not None,
                "reflexes": self.controller.reflex_stats()}

    @property
    def belief(self) -> BeliefSummary:
        """The robot's current belief summary (what a blindsearch controller acts on)."""
        return self.stepper.summary

    @property
    def heading(self) -> np.ndarray:
        """The direction-consistency reference a blindsearch controller gets next."""
        return self.stepper.heading_estimate

    def belief_particles(self) -> tuple[np.ndarray, np.ndarray]:
        """The robot's filter: ``(particles (N, 3), weights (N,))``."""
        return (np.asarray(self.stepper.tracker.particles),
                np.asarray(self.stepper.tracker.weights))


class BeliefObservation(gym.ObservationWrapper):
    """Adds the robot's own belief to the observation: ``x_hat`` (3,), ``U`` (1,, the
    entropy upper bound of the belief GMM, nats), ``heading`` (3,) and, with
    ``particles=n`` > 0, ``particles`` (n, 3) and ``weights`` (n,) (n evenly spaced
    particles of the filter, weights renormalised)."""

    def __init__(self, env: gym.Env, particles: int = 0) -> None:
        super().__init__(env)
        base = env.unwrapped
        if not isinstance(base, TableSearchEnv):
            raise TypeError("BeliefObservation wraps a TableSearchEnv")
        ws = base.scene.workspace
        extra: dict[str, spaces.Space] = {
            "x_hat": spaces.Box(ws.lo, ws.hi, (3,), np.float64),
            "U": spaces.Box(-np.inf, np.inf, (1,), np.float64),
            "heading": spaces.Box(-1.0, 1.0, (3,), np.float64),
        }
        self.n_particles = int(particles)
        if self.n_particles > 0:
            extra["particles"] = spaces.Box(np.tile(ws.lo, (self.n_particles, 1)),
                                            np.tile(ws.hi, (self.n_particles, 1)),
                                            (self.n_particles, 3), np.float64)
            extra["weights"] = spaces.Box(0.0, 1.0, (self.n_particles,), np.float64)
        self.observation_space = spaces.Dict({**env.observation_space.spaces, **extra})

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        base: TableSearchEnv = self.env.unwrapped
        st = base.stepper
        ws = base.scene.workspace
        out = dict(observation)
        out["x_hat"] = np.clip(np.asarray(st.summary.x_hat, dtype=np.float64), ws.lo, ws.hi)
        out["U"] = np.array([float(st.summary.U)])
        out["heading"] = np.clip(st.heading_estimate, -1.0, 1.0)
        if self.n_particles > 0:
            parts, w = base.belief_particles()
            idx = np.linspace(0, len(parts) - 1, self.n_particles).astype(int)
            ww = np.asarray(w, dtype=np.float64)[idx]
            out["particles"] = np.clip(np.asarray(parts, dtype=np.float64)[idx], ws.lo, ws.hi)
            out["weights"] = ww / ww.sum() if ww.sum() > 0 else np.full(len(idx), 1 / len(idx))
        return out
