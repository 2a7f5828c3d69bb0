"""One evaluation run (:func:`run_task`) and the store of finished runs (:class:`RunStore`).

A run's record is small and JSON: the outcome (reached, time, distance travelled, failure
and its cause), the belief's U on a fixed time grid (for the U-over-time curves), the path
decimated to 2 Hz (for the trajectory figures and the recording), and the wall time. Each
record is written atomically to ``DIR/runs/<experiment>/<config>/<index>.json`` the moment
the run finishes, so an evaluation that is killed loses only the runs in flight, and
``--resume`` runs only what has no record.
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from blindsearch.evaluate.plan import Task
from blindsearch.outputs import write_json
from blindsearch.scene import Scene

U_STEP = 1.0
"""Seconds between the samples of U kept per run."""
PATH_STEP = 0.5
"""Seconds between the path points kept per run."""
RELOCALISED = 0.02
"""A teleported run has re-localised when |x̂ - x| falls below this many metres again."""

#: Record fields that depend on the machine, not on the run (left out of comparisons).
TIMING_FIELDS = ("wall_time",)


@functools.lru_cache(maxsize=4)
def _policy(path: str | None) -> Any:
    from blindsearch.control.rollout import load_policy

    return None if path is None else load_policy(path)


def finite_or_none(v: Any) -> float | None:
    """``v`` as a float, or None when it is None or not finite (JSON has no NaN: None
    stands for 'no value')."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _tracker_params(cfg: dict[str, Any]) -> dict[str, Any]:
    """The belief tracker's settings an evaluation's configuration fixes."""
    out: dict[str, Any] = {"summary_hold": cfg.get("summary_hold", 0)}
    if cfg.get("jump_bayes_factor"):
        out["jump_bayes_factor"] = float(cfg["jump_bayes_factor"])
    # A plan without the key ran without the settled regeneration (to_dict leaves 0 out).
    out["settle_steps"] = int(cfg.get("settle_steps", 0))
    return out


def run_task(task: Task, shared: dict[str, Any]) -> dict[str, Any]:
    """Run one task; ``shared`` holds what every task of the evaluation has in common:
    ``config`` (:meth:`EvaluationConfig.to_dict`) and ``models`` (``{"model": path,
    "reference": path or None}``). Returns the run's record."""
    from blindsearch.control.controllers import make_controller
    from blindsearch.control.loop import run_episode
    from blindsearch.control.stepper import Teleport

    cfg = shared["config"]
    scene = Scene.from_dict(cfg["scene"])
    model = _policy(shared["models"].get(task["model"])) if task["model"] else None
    ctrl = make_controller(task["controller"], model=model, scene=scene,
                           reflexes=list(task["reflexes"]))
    tel = task.get("teleport")
    teleport = Teleport(target=tuple(tel["target"]), at_time=tel["at_time"]) if tel else None
    init = task.get("init")
    if init not in (None, "perfect", "workspace"):
        init = scene.start_region(init)  # the region as a box: the start stays as given
    seed = np.random.SeedSequence(task["seed"][0], spawn_key=tuple(task["seed"][1:]))
    res = run_episode(ctrl, scene, np.asarray(task["start"], dtype=float),
                      np.random.default_rng(seed), teleport=teleport, arm=cfg["arm"],
                      n_particles=cfg["n_particles"], init=init,
                      time_budget=cfg["time_budget"], belief_every=cfg["belief_every"],
                      tracker_params=_tracker_params(cfg))
    s, traj = res.summary, res.trajectory
    t = traj["t"].to_numpy()  # never empty: an episode runs at least one period
    u = np.interp(np.arange(0.0, t[-1] + 1e-9, U_STEP), t, traj["U"].to_numpy())
    # the first period at or after each PATH_STEP (none past the end), and the last one
    pick = np.searchsorted(t, np.arange(0.0, t[-1] + 1e-9, PATH_STEP))
    pick = np.unique(np.append(pick[pick < len(t)], len(t) - 1))
    path = traj[["x", "y", "z"]].to_numpy()[pick]
    relocalised_after = None
    if s.get("teleported_at") is not None:
        after = (t > s["teleported_at"] + 0.05) & (traj["err"].to_numpy() < RELOCALISED)
        if after.any():
            relocalised_after = float(t[np.flatnonzero(after)[0]] - s["teleported_at"])
    reflex_starts = {k: int(v.get("activations", 0)) for k, v in s["reflexes"].items()}
    return {
        "id": task["id"], "experiment": task["experiment"], "config": task["config"],
        "index": task["index"], "controller": task["controller"],
        "reflexes": list(task["reflexes"]), "start": [float(v) for v in s["start"]],
        "start_label": task["start_label"], "place": task.get("place"),
        "reached": bool(s["reached"]), "time": float(s["time"]),
        "distance": float(s["path_length"]), "final_error": finite_or_none(s["final_error"]),
        "localised_at": finite_or_none(s["localised_at"]), "failure": s["failure"],
        "lost_place": s["lost_place"], "end_place": s["end_place"],
        "end": [float(v) for v in s["end"]], "n_switches": int(s["n_switches"]),
        "reflex_starts": reflex_starts,
        "teleported_at": finite_or_none(s.get("teleported_at")),
        "recovered": s.get("recovered"), "relocalised_after": relocalised_after,
        "u": [finite_or_none(v) for v in u], "path": np.round(path, 4).tolist(),
        "wall_time": float(s["wall_time"]),
    }


class RunStore:
    """The finished runs of an evaluation directory: one JSON record per task id."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root) / "runs"

    def path(self, task_id: str) -> Path:
        return self.root / f"{task_id}.json"

    def put(self, record: dict[str, Any]) -> None:
        p = self.path(record["id"])
        p.parent.mkdir(parents=True, exist_ok=True)
        write_json(p, record)

    def get(self, task_id: str) -> dict[str, Any] | None:
        """The record of ``task_id``, or None when there is none or it cannot be read (a
        record is written atomically, so a torn one means the disk, not us: run it again)."""
        p = self.path(task_id)
        try:
            rec = json.loads(p.read_text())
        except (OSError, ValueError):
            return None
        return rec if isinstance(rec, dict) and rec.get("id") == task_id else None

    def missing(self, tasks: list[Task]) -> list[Task]:
        return [t for t in tasks if self.get(t["id"]) is None]

    def records(self, tasks: list[Task]) -> list[dict[str, Any]]:
        out = []
        for t in tasks:
            rec = self.get(t["id"])
            if rec is None:
                raise RuntimeError(f"run {t['id']} has no record")
            out.append(rec)
        return out
