"""What an evaluation runs: its configuration and the list of independent seeded runs.

An evaluation is a list of :class:`Task` s, plain JSON-able dicts, each one closed-loop
run: which experiment, which configuration (a controller with its safety reflexes), from
where, with which teleport, with which random stream. Nothing else decides a run's result,
so a task gives the same result in this process, in a local worker or on a Dask worker,
and a finished task never needs running again (``--resume``).

Every run starts with the belief the paper's robot has: uniform over its start region (the
``above`` region for starts uniform over the table), or, for the false-belief runs, the
true start (a perfect belief).

Pairing: run ``i`` of an experiment starts from the same point *and* draws from the same
random stream (``SeedSequence(seed, spawn_key=(experiment, i))``) in every configuration,
so differences between controllers are differences of the controllers, and the statistics
use the pairs (:mod:`blindsearch.stats`).

Experiments (names as in ``report.json``):

* ``comparison``: every controller from ``runs`` starts drawn uniformly over the table (the
  scene's ``above`` region: over the whole top, 10-20 cm up; the thesis's "uniform over
  the table");
* ``regions``: every controller from ``region_runs`` starts in each start region (the
  paper's four start areas; the trajectories of its Figure 6);
* ``ablations``: the learned controller (``gmr``) with each safety reflex switched off in
  turn, and with none, from the first ``ablation_runs`` of the comparison's starts (paired
  with the comparison's ``gmr`` runs);
* ``teleport``: the learned controller, started above the table with a perfect belief; at
  ``teleport_at`` seconds the true tip is moved to one of the paper's four places
  (``teleport_runs`` runs each) or to one of ``random_places`` random places over and
  beside the table (one run each), without telling the filter.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from blindsearch.belief.filter import DEFAULT_SETTLE_STEPS, jump_factor_ok
from blindsearch.control.loop import ROBOT_SUMMARY_HOLD
from blindsearch.errors import BadInput
from blindsearch.scene import Scene

EXPERIMENTS = ("comparison", "regions", "ablations", "teleport")
"""Experiment names, in report order."""

PAPER_PLACES: dict[str, tuple[float, float, float]] = {
    "middle, in the air": (0.0, 0.0, 0.15),
    "near the +x+y corner": (0.22, 0.32, 0.04),
    "near the +x-y corner": (0.22, -0.32, 0.04),
    "near the -x-y corner": (-0.22, -0.32, 0.04),
}
"""The paper's four teleport targets (section VI-C; metres, table frame)."""

ALL_CONTROLLERS = ("gmr", "gmr-plain", "greedy", "hybrid", "infogain", "coastal")
UNIFORM_REGION = "above"
Task = dict[str, Any]


@dataclass(frozen=True)
class EvaluationConfig:
    """Everything that decides an evaluation's runs (``report.json``'s ``"config"``).

    ``reflexes`` is ``"all"`` (every controller runs with every safety reflex: a fair
    comparison, the default) or ``"default"`` (the paper's setting: reflexes for the
    learned controllers only). ``reference`` adds the authors' model as configuration
    ``gmr-reference`` (the learned controller on it) when True.
    """

    controllers: tuple[str, ...] = ALL_CONTROLLERS
    runs: int = 100
    region_runs: int = 10
    ablation_runs: int = 50
    teleport_runs: int = 50
    random_places: int = 20
    teleport_at: float = 4.0
    reflexes: str = "all"
    reference: bool = False
    arm: str = "wam"
    seed: int = 0
    time_budget: float = 120.0
    n_particles: int = 1000
    belief_every: int = 2
    summary_hold: int = ROBOT_SUMMARY_HOLD
    jump_bayes_factor: float = 0.0
    settle_steps: int = DEFAULT_SETTLE_STEPS
    scene: dict[str, Any] = field(default_factory=lambda: Scene.default().to_dict())

    def __post_init__(self) -> None:
        from blindsearch.control.controllers import CONTROLLER_NAMES

        bad = [c for c in self.controllers if c not in CONTROLLER_NAMES]
        if bad:
            raise BadInput(f"unknown controller '{bad[0]}' (known: "
                           f"{', '.join(CONTROLLER_NAMES)})", where="option --controllers")
        if not self.controllers:
            raise BadInput("no controller to evaluate", where="option --controllers")
        if len(set(self.controllers)) != len(self.controllers):
            raise BadInput("a controller is named twice", where="option --controllers")
        for name in ("runs", "region_runs", "ablation_runs", "teleport_runs",
                     "random_places"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 0:
                raise BadInput(f"must be a whole number >= 0, got {v!r}",
                               where=f"option --{name.replace('_', '-')}")
        if self.runs < 1:
            raise BadInput("must be at least 1 (the comparison needs starts)",
                           where="option --runs")
        if self.ablation_runs > self.runs:
            raise BadInput(f"must be at most --runs ({self.runs}): the ablations reuse "
                           "the comparison's starts", where="option --ablation-runs")
        if self.reflexes not in ("all", "default"):
            raise BadInput(f"must be 'all' or 'default', got {self.reflexes!r}",
                           where="option --reflexes")
        if self.arm not in ("wam", "point"):
            raise BadInput(f"must be 'wam' or 'point', got {self.arm!r}", where="option --arm")
        if not self.time_budget > 0:
            raise BadInput(f"must be positive, got {self.time_budget}",
                           where="option --time-budget")
        teleports = self.teleport_runs + self.random_places > 0
        if not self.teleport_at > 0 or (teleports and not self.teleport_at < self.time_budget):
            raise BadInput(f"must lie inside the time budget, got {self.teleport_at}",
                           where="option --teleport-at")
        if self.n_particles < 10:
            raise BadInput(f"must be at least 10, got {self.n_particles}",
                           where="option --particles")
        if not isinstance(self.summary_hold, int) or self.summary_hold < 0:
            raise BadInput(f"must be a whole number >= 0, got {self.summary_hold!r}",
                           where="option --summary-hold")
        if not jump_factor_ok(self.jump_bayes_factor):
            raise BadInput(f"must be 0 (off) or above 1, got {self.jump_bayes_factor}",
                           where="option --jump-bayes-factor")
        if not isinstance(self.settle_steps, int) or self.settle_steps < 0:
            raise BadInput(f"must be a whole number >= 0, got {self.settle_steps!r}",
                           where="option --settle-steps")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["controllers"] = list(self.controllers)
        if not self.jump_bayes_factor:
            # off (the default): left out, so the plans and digests of evaluations made
            # before the option stay what they were (and --resume keeps working on them)
            del d["jump_bayes_factor"]
        if not self.settle_steps:
            # the same: 0 was the default until the settled regeneration became it, and a
            # plan without the key is read back as 0 (from_dict)
            del d["settle_steps"]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EvaluationConfig:
        d = dict(d)
        d["controllers"] = tuple(d["controllers"])
        d.setdefault("summary_hold", 0)  # plans written before the hold refit every step
        d.setdefault("settle_steps", 0)  # and before the settled regeneration, none
        return cls(**d)

    def digest(self) -> str:
        """A hash of the configuration (what ``--resume`` checks before reusing runs)."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def configurations(config: EvaluationConfig) -> dict[str, dict[str, Any]]:
    """The comparison's configurations: ``{name: {"controller", "model", "reflexes"}}``;
    ``model`` is ``"model"`` (the evaluated one), ``"reference"`` or None."""
    from blindsearch.control.controllers import NEEDS_MODEL
    from blindsearch.control.reflexes import reflex_names

    out = {}
    for c in config.controllers:
        out[c] = {"controller": c, "model": "model" if c in NEEDS_MODEL else None,
                  "reflexes": reflex_names(config.reflexes, c)}
    if config.reference:
        out["gmr-reference"] = {"controller": "gmr", "model": "reference",
                                "reflexes": reflex_names(config.reflexes, "gmr")}
    return out


def ablations(config: EvaluationConfig) -> dict[str, dict[str, Any]]:
    """The learned controller with each of its reflexes off in turn, and with none."""
    from blindsearch.control.reflexes import reflex_names

    full = reflex_names("all", "gmr")
    out = {f"gmr without {r}": {"controller": "gmr", "model": "model",
                                "reflexes": [n for n in full if n != r]} for r in full}
    out["gmr without reflexes"] = {"controller": "gmr", "model": "model", "reflexes": []}
    return out


def uniform_starts(scene: Scene, n: int, seed: int) -> np.ndarray:
    """``n`` starts uniform over the table (the ``above`` region), from their own stream."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1000,)))
    return scene.start_region(UNIFORM_REGION).sample(n, rng)


def random_places(scene: Scene, n: int, seed: int) -> list[tuple[float, float, float]]:
    """``n`` teleport targets uniform over the workspace from the table top's height up to
    5 cm below the workspace's ceiling, over and beside the table, none inside a solid or
    on the goal."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1001,)))
    ws = scene.workspace
    lo = np.array([ws.lo[0], ws.lo[1], scene.table_top + 0.01])
    hi = np.array([ws.hi[0], ws.hi[1], ws.hi[2] - 0.05])
    out: list[tuple[float, float, float]] = []
    while len(out) < n:
        p = rng.uniform(lo, hi)
        if scene.feasible(p[None])[0] and not scene.goal_touched(p[None])[0]:
            out.append(tuple(float(v) for v in p))
    return out


def _task(experiment: str, name: str, cfg: dict[str, Any], index: int, seed_key: tuple,
          start: Any, label: str, seed: int, **extra: Any) -> Task:
    # The robot knows which region it starts in (the paper's setting): its initial belief
    # is that region, uniform ("uniform" starts: the above region they are drawn from).
    extra.setdefault("init", UNIFORM_REGION if label == "uniform" else label)
    return {"id": f"{experiment}/{name}/{index:04d}", "experiment": experiment,
            "config": name, "index": index, **cfg,
            "start": [float(v) for v in start], "start_label": label,
            "seed": [int(seed), *seed_key], **extra}


def build_tasks(config: EvaluationConfig) -> list[Task]:
    """Every run of the evaluation, in a fixed order (ids unique)."""
    scene = Scene.from_dict(config.scene)
    confs = configurations(config)
    tasks: list[Task] = []
    starts = uniform_starts(scene, config.runs, config.seed)
    for name, cfg in confs.items():
        for i, p in enumerate(starts):
            tasks.append(_task("comparison", name, cfg, i, (0, i), p, "uniform", config.seed))
    regions = [r.name for r in scene.start_regions]
    rng = np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(1002,)))
    region_starts = {r: scene.start_region(r).sample(config.region_runs, rng) for r in regions}
    for name, cfg in confs.items():
        for k, r in enumerate(regions):
            for j, p in enumerate(region_starts[r]):
                i = k * config.region_runs + j
                tasks.append(_task("regions", name, cfg, i, (1, i), p, r, config.seed))
    if "gmr" in config.controllers:
        for name, cfg in ablations(config).items():
            for i, p in enumerate(starts[:config.ablation_runs]):
                tasks.append(_task("ablations", name, cfg, i, (0, i), p, "uniform",
                                   config.seed))
        gmr = confs["gmr"]
        places = [(n, p) for n, p in PAPER_PLACES.items() for _ in range(config.teleport_runs)]
        places += [("random", p) for p in random_places(scene, config.random_places,
                                                         config.seed)]
        trng = np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(1003,)))
        tstarts = scene.start_region(UNIFORM_REGION).sample(len(places), trng)
        for i, ((place, target), p) in enumerate(zip(places, tstarts, strict=True)):
            tasks.append(_task("teleport", "gmr", gmr, i, (2, i), p, UNIFORM_REGION,
                               config.seed, place=place,
                               teleport={"target": list(target), "at_time": config.teleport_at},
                               init="perfect"))
    return tasks
