"""Many closed-loop runs as independent seeded tasks, written to a rollout directory.

Layout (what ``blindsearch view`` reads)::

    DIR/config.json                  resolved configuration (controller, arm, seeds, ...)
    DIR/summary.parquet              one row per run (the runs' summary.json, flattened)
    DIR/trajectories.png             every run over the table (top and side views)
    DIR/run_000/trajectory.parquet   one row per control period (recorder.TRAJECTORY_COLUMNS)
    DIR/run_000/summary.json         reached, time, path length, final error, reflexes ...
    DIR/run_000/particles.npz        decimated particles (only with record_particles > 0)
    DIR/model/                       the policy the runs used (model.json + gmm.npz), when
                                     there is one: a view follows no path out of DIR

Each run is one task ``(index, seed, spec)``: the run's random stream is the index-th child
of ``numpy.random.SeedSequence(seed)``, so a run's result does not depend on how many
workers ran it or in which order. The directory is built under a temporary sibling and
moved into place at the end (nothing half-written); each file in it is written atomically.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from blindsearch.outputs import atomic_directory, atomic_path, write_config, write_json
from blindsearch.parallel import map_tasks, resolve_workers
from blindsearch.scene import Scene


def load_policy(model: Any) -> Any:
    """A PolicyModel from a model, a model file/directory, or one of the authors' folders.

    A directory holding ``mu.txt``, ``sigma.txt`` and ``pi.txt`` is read with
    :func:`blindsearch.models.import_chambrier` (default U bounds).
    """
    if model is None or not isinstance(model, str | Path):
        return model
    from blindsearch import models

    p = Path(model)
    if p.is_dir() and (p / "mu.txt").exists() and (p / "sigma.txt").exists():
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the repair warning is printed by import-model
            return models.import_chambrier(p)
    return models.load(p)


def run_starts(scene: Scene, runs: int, start_region: str | None = None,
               start: Any = None) -> list[Any]:
    """The start of each run: a fixed point, one region, or the scene's regions in turn."""
    if start is not None:
        p = [float(v) for v in np.asarray(start, dtype=float).reshape(3)]
        return [p] * runs
    if start_region is not None:
        scene.start_region(start_region)  # BadInput on an unknown name
        return [start_region] * runs
    names = [r.name for r in scene.start_regions]
    return [names[i % len(names)] for i in range(runs)]


def _flatten(summary: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in summary.items():
        if k == "timing":
            for kk, vv in v.items():
                out[f"timing_{kk}"] = vv
        elif k == "reflexes":  # {name: {"activations": n, "seconds": s, ...}}
            for name, stats in v.items():
                for kk, vv in stats.items():
                    out[f"reflex_{name}_{kk}"] = vv
        elif k == "left_table":  # where the tip first went off the table (or None)
            for kk in ("t", "x", "y", "z", "from"):
                out[f"left_table_{kk}"] = None if v is None else v[kk]
        elif k in ("start", "end", "teleport_target"):
            for a, vv in zip("xyz", v if v is not None else [np.nan] * 3, strict=True):
                out[f"{k}_{a}"] = vv
        else:
            out[k] = v
    return out


def rollout_task(index: int, seed: np.random.SeedSequence, spec: dict[str, Any]
                 ) -> dict[str, Any]:
    """Run one episode from ``spec`` and write ``spec['dir']/run_{index:03d}``.

    ``spec`` holds plain things only (picklable): the scene dict, the model (a PolicyModel
    or a path), controller name and parameters, the start, the teleport, episode keyword
    arguments, the output directory.
    """
    from blindsearch.control.controllers import make_controller
    from blindsearch.control.loop import run_episode
    from blindsearch.control.stepper import Teleport

    scene = Scene.from_dict(spec["scene"])
    model = load_policy(spec.get("model"))
    ctrl = make_controller(spec["controller"], model=model, scene=scene,
                           **dict(spec.get("controller_params") or {}))
    tel = spec.get("teleport")
    teleport = Teleport(**tel) if tel else None
    rng = np.random.default_rng(seed)
    res = run_episode(ctrl, scene, spec["starts"][index], rng, teleport=teleport,
                      arm=spec["arm"], **dict(spec.get("episode") or {}))
    run_dir = Path(spec["dir"]) / f"run_{index:03d}"
    run_dir.mkdir(parents=True, exist_ok=True)
    with atomic_path(run_dir / "trajectory.parquet") as tmp:
        res.trajectory.to_parquet(tmp, index=False)
    summary = {"run": index, **res.summary}
    write_json(run_dir / "summary.json", summary)
    if res.particles is not None:
        with atomic_path(run_dir / "particles.npz") as tmp:
            np.savez_compressed(tmp, **res.particles)
    return summary


def plot_trajectories(scene: Scene, trajectories: list[pd.DataFrame],
                      summaries: list[dict[str, Any]], path: str | Path,
                      title: str = "") -> Path:
    """PNG of the runs over the table: top view (x, y) and side view (x, z).

    Green: reached the goal; red: did not. A dot marks each start, a cross each teleport.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 5.2),
                                 gridspec_kw={"width_ratios": [1.0, 1.1]})
    t, g = scene.table, scene.goal
    for a, (i, j) in ((ax, (0, 1)), (bx, (0, 2))):
        a.add_patch(Rectangle((t.lo[i], t.lo[j]), t.size[i], t.size[j], fc="0.9", ec="0.3"))
        a.add_patch(Rectangle((g.lo[i], g.lo[j]), g.size[i], g.size[j], fc="gold", ec="k"))
    for df, s in zip(trajectories, summaries, strict=True):
        col = "tab:green" if s.get("reached") else "tab:red"
        for a, (i, j) in ((ax, ("x", "y")), (bx, ("x", "z"))):
            a.plot(df[i], df[j], color=col, lw=0.8, alpha=0.8)
            if len(df):
                a.plot(df[i].iloc[0], df[j].iloc[0], "o", color=col, ms=3)
            if "teleported" in df and df["teleported"].any():
                r = df[df["teleported"]].iloc[0]
                a.plot(r[i], r[j], "kx", ms=6)
    ws = scene.workspace
    ax.set(xlim=(ws.lo[0], ws.hi[0]), ylim=(ws.lo[1], ws.hi[1]), xlabel="x (m)",
           ylabel="y (m)", title="top view", aspect="equal")
    bx.set(xlim=(ws.lo[0], ws.hi[0]), ylim=(ws.lo[2], ws.hi[2]), xlabel="x (m)",
           ylabel="z (m)", title="side view")
    n = len(summaries)
    k = sum(bool(s.get("reached")) for s in summaries)
    fig.suptitle(f"{title}  reached {k}/{n}".strip())
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return path


def aggregate(summary: pd.DataFrame, by: tuple[str, ...] = ("controller",)) -> pd.DataFrame:
    """Success rate, median path length and time (of the successful runs), per group."""
    rows = []
    for key, grp in summary.groupby(list(by), dropna=False, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        ok = grp[grp["reached"].astype(bool)]
        rows.append({**dict(zip(by, key, strict=True)), "runs": len(grp),
                     "success": float(grp["reached"].mean()),
                     "median_path_m": float(ok["path_length"].median()) if len(ok) else np.nan,
                     "median_time_s": float(ok["time"].median()) if len(ok) else np.nan,
                     "median_switches": float(grp["n_switches"].median())})
    return pd.DataFrame(rows)


def failure_breakdown(summary: pd.DataFrame) -> pd.DataFrame:
    """Failed runs counted by (start region, why, where the tip first slid off the table,
    where the belief was lost for good, where the tip ended): the failure analysis of a
    rollout ("-": did not happen)."""
    failed = summary[~summary["reached"].astype(bool)]
    cols = [c for c in ("start_region", "failure", "left_table_from", "lost_place",
                        "end_place") if c in failed.columns]
    if failed.empty:
        return pd.DataFrame(columns=[*cols, "runs"])
    fill = {c: "-" for c in ("lost_place", "left_table_from") if c in failed.columns}
    return (failed.fillna(fill).groupby(cols, dropna=False).size()
            .rename("runs").reset_index())


def run_rollouts(model: Any, controller: str, runs: int, out: str | Path, *,
                 scene: Scene | None = None, start_region: str | None = None,
                 start: Any = None, teleport: dict[str, Any] | None = None, seed: int = 0,
                 workers: int | None = 1, arm: str | None = None,
                 controller_params: dict[str, Any] | None = None,
                 episode: dict[str, Any] | None = None, extra_config: dict[str, Any] | None = None,
                 plot: bool = True) -> pd.DataFrame:
    """Run ``runs`` seeded episodes of ``controller`` and write them under ``out``.

    Parameters
    ----------
    model : PolicyModel, path or None
        The policy (None for ``greedy`` / ``infogain``); a path is loaded by each task.
    controller : str
        A name from :data:`blindsearch.control.CONTROLLER_NAMES`.
    runs : int
        Number of runs.
    out : path
        The rollout directory (replaced if it exists).
    scene : Scene, optional
        Default :meth:`Scene.default`.
    start_region, start
        Where the runs start (see :func:`run_starts`); default: the scene's regions in turn.
    teleport : dict, optional
        Keyword arguments of :class:`blindsearch.control.Teleport`.
    seed : int
        Root of every run's random stream.
    workers : int
        Processes (1 = this process).
    arm : "wam" or "point", optional
        Default: "wam" when MuJoCo imports (as ``blindsearch rollout``), else "point".
    controller_params, episode : dict, optional
        Keyword arguments for :func:`make_controller` and :func:`run_episode`.

    Returns
    -------
    pandas.DataFrame
        One row per run (also written as ``summary.parquet``).
    """
    from blindsearch.control.controllers import make_controller
    from blindsearch.errors import BadInput

    scene = scene or Scene.default()
    if arm is None:
        from blindsearch.control.arm import default_arm

        arm = default_arm()
    if runs < 1:
        raise BadInput("--runs must be at least 1")
    policy = load_policy(model)
    # Build one controller here so that a bad name or parameter fails before any work.
    probe = make_controller(controller, model=policy, scene=scene,
                            **dict(controller_params or {}))
    starts = run_starts(scene, runs, start_region, start)
    seeds = np.random.SeedSequence(seed).spawn(runs)
    out = Path(out)
    with atomic_directory(out) as tmp:
        spec = {"scene": scene.to_dict(), "model": model if isinstance(model, str | Path)
                else policy, "controller": controller,
                "controller_params": dict(controller_params or {}), "starts": starts,
                "teleport": dict(teleport) if teleport else None, "arm": arm,
                "episode": dict(episode or {}), "dir": str(tmp)}
        summaries = map_tasks(rollout_task, [(i, seeds[i], spec) for i in range(runs)],
                              workers=workers, desc=f"rollout {controller}")
        table = pd.DataFrame([_flatten(s) for s in summaries])
        with atomic_path(tmp / "summary.parquet") as f:
            table.to_parquet(f, index=False)
        if plot:
            trajs = [pd.read_parquet(tmp / f"run_{i:03d}" / "trajectory.parquet",
                                     columns=["x", "y", "z", "teleported"])
                     for i in range(runs)]
            plot_trajectories(scene, trajs, summaries, tmp / "trajectories.png",
                              title=controller)
        from blindsearch.models import PolicyModel, save

        # The model travels with the runs: `blindsearch view` follows no path that a
        # directory's own files name out of it (a crafted config.json must not make it read
        # elsewhere), so this copy is what it draws the modes from.
        kept = isinstance(policy, PolicyModel)
        if kept:
            save(policy, tmp / "model")
        write_config(tmp, {
            "command": "rollout", "controller": controller, "controller_config": probe.config(),
            "model": str(model) if isinstance(model, str | Path) else (
                None if policy is None else "<in memory>"),
            # The copy above, relative to this directory (which may be moved or renamed).
            "model_relative": "model" if kept else None,
            "model_provenance": None if policy is None else policy.provenance,
            "u_feature": None if policy is None else policy.u_feature,
            "u_bounds": None if policy is None else list(policy.u_bounds),
            "runs": runs, "seed": seed, "workers": resolve_workers(workers), "arm": arm,
            "starts": starts, "start_region": start_region,
            "teleport": dict(teleport) if teleport else None, "episode": dict(episode or {}),
            "scene": scene.to_dict(), **(extra_config or {}),
        })
    return table
