"""The closed search loop: one episode of a controller on an arm, from a start to the goal.

:func:`run_episode` builds the arm and the belief tracker, then advances a
:class:`~blindsearch.control.stepper.Stepper` one control period at a time until the goal
block is touched or the time budget is spent, recording each period
(:class:`~blindsearch.control.recorder.Recorder`) and summarising the run
(:func:`~blindsearch.control.metrics.episode_summary`). The arm is a
:class:`blindsearch.control.wam.WamArm` (MuJoCo, impedance control) or the kinematic
:class:`blindsearch.control.kinematic.PointProbe` (:func:`blindsearch.control.arm.make_arm`).

Choices (named parameters of :func:`run_episode`; the stepper's own are in
:mod:`blindsearch.control.stepper`):

* ``init``: the initial belief. "region" (uniform over the start region: the
  demonstrators' protocol, the default when the start is a region), "workspace" (uniform
  over the workspace: the default for an explicit start point), "perfect" (every particle
  within 1 mm of the true start), or anything the tracker's ``init`` accepts.
* ``uniform_rate``: recovery particles re-drawn uniformly over the workspace per second
  of simulated time (the filter re-draws a fraction per belief step).
* Fault injection (:class:`Teleport`): the true tip is moved at a given time, or when a
  belief field (default ``sigma_max``, the largest standard deviation of the heaviest
  belief component) first falls below a threshold, i.e. once localised. The filter is
  not told.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from blindsearch.belief import BeliefTracker
from blindsearch.control.arm import Arm, make_arm
from blindsearch.control.controllers import SearchController
from blindsearch.control.metrics import episode_summary
from blindsearch.control.recorder import Recorder
from blindsearch.control.stepper import Stepper, Teleport
from blindsearch.scene import Box, Scene, StartRegion


@dataclass
class EpisodeResult:
    """One closed-loop run.

    Attributes
    ----------
    reached : bool
        The goal block was touched within the time budget.
    path_length : float
        Length of the true fingertip path (m).
    duration : float
        Simulated time (s) until the goal was touched or the budget ran out.
    trajectory : pandas.DataFrame
        One row per control period (see
        :data:`blindsearch.control.recorder.TRAJECTORY_COLUMNS`).
    summary : dict
        reached, time, path length, final error, mode switches, per-reflex statistics,
        where it ended and why it failed, timings (see
        :func:`blindsearch.control.metrics.episode_summary`).
    particles : dict or None
        Decimated particles (``t`` (M,), ``particles`` (M, n, 3), ``weights`` (M, n))
        when asked for.
    """

    reached: bool
    path_length: float
    duration: float
    trajectory: pd.DataFrame
    summary: dict[str, Any]
    particles: dict[str, np.ndarray] | None = field(default=None, repr=False)


def resolve_start(scene: Scene, start: Any, rng: np.random.Generator
                  ) -> tuple[np.ndarray, StartRegion | None]:
    """The true start: a point as given, or drawn from a start region (by name); and the
    region (None for a point)."""
    if isinstance(start, str):
        start = scene.start_region(start)
    if isinstance(start, StartRegion):
        return start.sample(1, rng)[0], start
    p = np.asarray(start, dtype=float).reshape(3)
    if not np.all(np.isfinite(p)):
        raise ValueError("start must be finite")
    return p, None


def resolve_init(init: Any, start: np.ndarray, region: StartRegion | None, n: int,
                 rng: np.random.Generator) -> Any:
    """The tracker's ``init`` for an initial belief named as in :func:`run_episode`."""
    if init is None:
        init = "region" if region is not None else "workspace"
    if isinstance(init, str):
        if init == "region":
            if region is None:
                raise ValueError("init='region' needs a start region")
            return region
        if init == "workspace":
            return None
        if init == "perfect":
            return start + rng.normal(0.0, 0.001, size=(n, 3))
        raise ValueError(f"unknown init '{init}' (region, workspace, perfect)")
    if isinstance(init, Box | StartRegion):
        return init
    return np.asarray(init, dtype=float)


ROBOT_SUMMARY_HOLD = 4
"""Belief steps the robot's tracker may hold its belief GMM between refits while the
particle set has not changed materially (``BeliefTracker(summary_hold=...)``; 0 refits at
every step). docs/belief.md, "Holding the summary", has what it costs and changes."""


def make_tracker(scene: Scene, n_particles: int, rng: np.random.Generator, init: Any,
                 belief_every: int = 2, control_rate: float = 100.0,
                 uniform_rate: float | None = 0.1, **params: Any) -> BeliefTracker:
    """The robot's belief tracker: the robot motion model (its odometry, J(q) q̇, is
    precise) with the belief step's real duration for its diffusion term,
    ``uniform_rate`` recovery particles per second (see :func:`run_episode`) and the
    summary held for up to :data:`ROBOT_SUMMARY_HOLD` steps, unless ``params`` say
    otherwise."""
    from blindsearch.belief import ROBOT_MOTION

    tp = {"motion": ROBOT_MOTION, "dt": belief_every / control_rate,
          "summary_hold": ROBOT_SUMMARY_HOLD, **params}
    if uniform_rate is not None and "uniform_fraction" not in tp:
        tp["uniform_fraction"] = min(0.5, uniform_rate * belief_every / control_rate)
    return BeliefTracker(scene, n_particles=n_particles, rng=rng, init=init, **tp)


def run_episode(controller: SearchController, scene: Scene, start: Any, rng: np.random.Generator,
                teleport: Teleport | None = None, *, arm: str | Arm = "wam",
                n_particles: int = 1000, init: Any = None, time_budget: float = 120.0,
                control_rate: float = 100.0, belief_every: int = 2,
                filter_noise: float | None = None, heading: str = "measured",
                tracker_params: dict[str, Any] | None = None,
                arm_params: dict[str, Any] | None = None, record_particles: int = 0,
                particles_every: int = 10, uniform_rate: float | None = 0.1,
                tracker: BeliefTracker | None = None, walls: bool = True) -> EpisodeResult:
    """Run one closed-loop search.

    Parameters
    ----------
    controller : SearchController
        From :func:`blindsearch.control.make_controller` (with its reflexes).
    scene : Scene
        The map.
    start : (3,) array, StartRegion or str
        The true start of the fingertip, or a start region (name) to draw it from.
    rng : numpy.random.Generator
        The episode's random stream (split into start, filter, controller and arm streams).
    teleport : Teleport, optional
        Fault injection.
    arm : "point", "wam", or an Arm
        The embodiment: the simulated WAM by default, as ``blindsearch rollout --arm`` and
        the Gymnasium environment; ``"point"`` is the kinematic probe (fast, for tests).
    n_particles : int
        Particles of the belief filter.
    init : str, Box, StartRegion or (N, 3) array, optional
        The initial belief (see the module docstring).
    time_budget : float
        Simulated seconds before the run is declared a failure.
    control_rate : float
        Control periods per second.
    belief_every, heading, filter_noise
        See :class:`~blindsearch.control.stepper.Stepper`.
    tracker_params, arm_params : dict, optional
        Extra keyword arguments for the tracker and the arm.
    record_particles, particles_every : int
        Keep that many particles (evenly spaced indices) every ``particles_every`` belief
        steps for viewers (0 = none).
    uniform_rate : float or None
        Fraction of the particles re-drawn uniformly over the workspace *per second*
        (the recovery particles of method.md section 2): ``uniform_rate * belief_every /
        control_rate`` per belief step. 0.1/s is the 1 % per step of a 10 Hz
        reconstruction, which keeps the robot's belief (and so its U) diffusing in the air
        at the rate the policy saw in training. None = the tracker's default per step.
    tracker : BeliefTracker, optional
        A ready tracker to use instead of building one (tests, benchmarks).
    walls : bool
        The belief is told when the arm is held against a workspace wall (default True;
        see :class:`~blindsearch.control.stepper.Stepper`).

    Returns
    -------
    EpisodeResult
    """
    r_start, r_filter, r_ctrl, r_arm = rng.spawn(4)
    start_pos, region = resolve_start(scene, start, r_start)
    dt = 1.0 / control_rate
    arm_obj = make_arm(arm, scene, control_rate, rng=r_arm, **(arm_params or {}))
    arm_obj.reset(start_pos)
    if tracker is None:
        init_obj = resolve_init(init, start_pos, region, n_particles, r_start)
        tracker = make_tracker(scene, n_particles, r_filter, init_obj, belief_every,
                               control_rate, uniform_rate, **(tracker_params or {}))
    controller.reset(r_ctrl)
    stepper = Stepper(arm_obj, tracker, controller, dt, belief_every, heading, filter_noise,
                      teleport, walls)
    rec = Recorder(int(np.ceil(time_budget * control_rate)) + 2, record_particles)
    err_before = float("nan")
    wall0 = time.perf_counter()
    reached = False
    while not reached and stepper.t < time_budget - 1e-9:
        period = stepper.step()
        if rec.n_particles and period.fresh and stepper.n_belief % particles_every == 1:
            rec.particles(period.t0, tracker)
        rec.row(period, stepper.summary, controller)
        reached = bool(period.info.goal_touched)
        if period.teleported:  # the row holds the tip and belief just before the jump
            err_before = rec.last("err")
            rec.mark_teleport()
    traj = rec.trajectory()
    summary = episode_summary(
        scene, traj, controller=controller.name, reflexes=controller.reflex_stats(),
        start=start_pos, region=region,
        teleport_target=None if teleport is None else teleport.target,
        teleported_at=stepper.teleported_at, error_before_teleport=err_before,
        belief_steps=stepper.n_belief, control_rate=control_rate,
        wall_time=time.perf_counter() - wall0, timing=stepper.timing)
    return EpisodeResult(reached, summary["path_length"], summary["time"], traj, summary,
                         rec.particle_record())
