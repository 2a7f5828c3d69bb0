"""The experimental protocol: subjects x trials x start regions, one seeded task each.

Like the paper's experiment (section III-A): every subject repeats the search from each
start region in turn (trial ``j`` of subject ``s`` starts in region ``(s + j) mod R``,
so the regions rotate and every region is used about equally often), the start is drawn
uniformly from the region (the ``above`` region spans the table, so starts cover
anywhere above it too), the demonstrator is disoriented (its prior is uniform over the
start volume), and the episode ends when the goal block is touched or after
``time_limit`` seconds.

The demonstrator runs at ``sim_rate`` (default 10 Hz: a step of about 1 cm at a careful
blind reach of 10 cm/s, so that the 5 mm edge band is felt for a step or two) and is
recorded every ``sim_rate / fps`` steps (default ``fps`` = 10 Hz: every step). A recorded
frame holds the true (tracked) position, the demonstrator's believed position after
sensing there, and the strategy of the action it then took. The paper's 150
demonstrations gave about 20,000 triples (~130 per trial), so its motion-capture stream
(~100 Hz) was decimated to a few Hz; the default protocol here gives about 22,000 frames
at 10 Hz (``fps=5`` gives about 11,000, the same trajectories decimated).

Each episode is an independent task (:func:`blindsearch.parallel.map_tasks`) seeded from
``(seed, episode index)`` only, so the result does not depend on the number of workers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from blindsearch.scene import Scene, StartRegion
from blindsearch.synth.demonstrator import Action, Demonstrator, Style
from blindsearch.synth.population import (
    PopulationParams,
    SubjectParams,
    draw_subject,
    draw_trial_style,
)
from blindsearch.synth.world import Observation, World

DEFAULT_FPS = 10.0
DEFAULT_SIM_RATE = 10.0
DEFAULT_TIME_LIMIT = 90.0


@dataclass(frozen=True)
class ProtocolParams:
    """Size and timing of a synthetic experiment."""

    subjects: int = 15
    trials: int = 10
    fps: float = DEFAULT_FPS
    sim_rate: float = DEFAULT_SIM_RATE
    time_limit: float = DEFAULT_TIME_LIMIT
    regions: tuple[str, ...] | None = None   # None: all of the scene's start regions
    belief_backend: str = "filter"
    population: PopulationParams = field(default_factory=PopulationParams)


@dataclass(frozen=True)
class EpisodePlan:
    """One planned episode (plain data: it travels to a worker process)."""

    index: int
    subject: SubjectParams
    trial: int
    region: StartRegion


@dataclass
class EpisodeResult:
    """One simulated episode.

    ``frames``: t, x, y, z (true), belief_x/y/z, strategy, plus the commanded velocity
    ``cmd_vx/vy/vz``, the demonstrator's ``confidence`` and the true sensation ``s_*``.
    ``observations`` / ``actions``: the streams in and out of the demonstrator.
    """

    frames: pd.DataFrame
    meta: dict
    observations: list[Observation]
    actions: list[Action]


def plan_protocol(scene: Scene, params: ProtocolParams, seed: int) -> list[EpisodePlan]:
    """Draw the subjects and lay out the episodes (subject-major, trials rotating regions)."""
    names = params.regions or tuple(r.name for r in scene.start_regions)
    regions = [scene.start_region(n) for n in names]
    pop_rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0]))
    subjects = [draw_subject(i, pop_rng, params.population) for i in range(params.subjects)]
    plans = []
    for s, subj in enumerate(subjects):
        for j in range(params.trials):
            plans.append(EpisodePlan(len(plans), subj, j, regions[(s + j) % len(regions)]))
    return plans


def episode_rngs(seed: int, index: int) -> tuple[np.random.Generator, ...]:
    """Independent generators (style, start, world, demonstrator) of episode ``index``."""
    seqs = np.random.SeedSequence([int(seed), 1, int(index)]).spawn(4)
    return tuple(np.random.default_rng(s) for s in seqs)


def run_episode(scene: Scene, style: Style, world: World, demonstrator: Demonstrator,
                time_limit: float) -> tuple[list[Observation], list[Action], np.ndarray]:
    """Close the loop world -> observation -> demonstrator -> velocity -> world.

    The demonstrator only ever receives observations. Returns the observation and action
    streams and the (T, 3) true positions (one per observation).
    """
    dt = world.dt
    n_max = int(round(time_limit / dt)) + 1
    obs = world.observe()
    observations, actions, positions = [], [], []
    for _ in range(n_max):
        positions.append(world.position)
        observations.append(obs)
        act = demonstrator.act(obs)
        actions.append(act)
        if obs.touched or len(positions) == n_max:
            break
        obs = world.step(act.velocity)
    return observations, actions, np.asarray(positions)


def decimation(fps: float, sim_rate: float) -> int:
    """Steps per recorded frame; ``sim_rate`` must be a whole multiple of ``fps``."""
    k = sim_rate / fps
    if fps <= 0 or sim_rate <= 0 or abs(k - round(k)) > 1e-9 or round(k) < 1:
        raise ValueError(f"sim_rate ({sim_rate} Hz) must be a whole multiple of fps ({fps} Hz)")
    return int(round(k))


def simulate_episode(scene: Scene, plan: EpisodePlan, seed: int, fps: float = DEFAULT_FPS,
                     time_limit: float = DEFAULT_TIME_LIMIT,
                     belief_backend: str = "filter",
                     sim_rate: float = DEFAULT_SIM_RATE) -> EpisodeResult:
    """Simulate one planned episode (the unit task of :func:`simulate`).

    ``frames`` are recorded at ``fps``; ``observations`` / ``actions`` are every step at
    ``sim_rate``. The last step (goal touched, or time out) is always recorded.
    """
    every = decimation(fps, sim_rate)
    r_style, r_start, r_world, r_demo = episode_rngs(seed, plan.index)
    style = draw_trial_style(plan.subject, r_style)
    dt = 1.0 / sim_rate
    start = plan.region.sample(1, r_start)[0]
    for _ in range(100):  # a start inside a solid is redrawn (regions sit in the air)
        if scene.feasible(start[None])[0]:
            break
        start = plan.region.sample(1, r_start)[0]
    world = World(scene, start, r_world, dt, style.odometry)
    demo = Demonstrator(scene, style, plan.region.box, r_demo, dt, belief_backend=belief_backend)
    observations, actions, pos = run_episode(scene, style, world, demo, time_limit)
    path_length = float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum())
    keep = np.arange(0, len(pos), every)
    if keep[-1] != len(pos) - 1:
        keep = np.append(keep, len(pos) - 1)
    pos = pos[keep]
    sens = np.array([observations[i].sensation for i in keep])
    acts = [actions[i] for i in keep]
    bel = np.array([a.x_hat for a in acts])
    cmd = np.array([a.velocity for a in acts])
    frames = pd.DataFrame({
        "t": keep * dt,
        "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2],
        "belief_x": bel[:, 0], "belief_y": bel[:, 1], "belief_z": bel[:, 2],
        "strategy": [a.strategy for a in acts],
        "confidence": [a.confidence for a in acts],
        "corner_belief": [a.corner_mass for a in acts],
        "cmd_vx": cmd[:, 0], "cmd_vy": cmd[:, 1], "cmd_vz": cmd[:, 2],
        "s_corner": sens[:, 0], "s_edge": sens[:, 1], "s_surface": sens[:, 2],
        "s_air": sens[:, 3],
    })
    reached = bool(observations[-1].touched)
    meta = {
        "subject": plan.subject.name,
        "trial": int(plan.trial),
        "start_region": plan.region.name,
        "style": style.to_json(),
        "risk": style.risk,
        "turn": style.turn,
        "reached": reached,
        "path_length": path_length,
        "belief_resets": int(demo.belief.n_resets),
        "start_x": float(start[0]), "start_y": float(start[1]), "start_z": float(start[2]),
    }
    return EpisodeResult(frames, meta, observations, actions)


def _task(scene: Scene, plan: EpisodePlan, seed: int, fps: float, time_limit: float,
          backend: str, sim_rate: float) -> tuple[pd.DataFrame, dict]:
    r = simulate_episode(scene, plan, seed, fps, time_limit, backend, sim_rate)
    return r.frames, r.meta


def simulate(scene: Scene, params: ProtocolParams = ProtocolParams(), seed: int = 0,
             workers: int | None = 1) -> list[tuple[pd.DataFrame, dict]]:
    """Simulate the whole protocol: a list of (frames, meta), in episode order."""
    from blindsearch.parallel import map_tasks

    decimation(params.fps, params.sim_rate)  # fail early, not in a worker
    plans = plan_protocol(scene, params, seed)
    tasks = [(scene, p, int(seed), params.fps, params.time_limit, params.belief_backend,
              params.sim_rate) for p in plans]
    return map_tasks(_task, tasks, workers=workers, desc="synth")
