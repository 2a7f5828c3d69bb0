"""``blindsearch evaluate``: the paper's experiments on a policy, as one resumable command.

:func:`evaluate` plans every run (:mod:`blindsearch.evaluate.plan`: paired starts and
random streams, the comparison, the start regions, the ablations, the false beliefs), runs
the ones without a record in local worker processes or on a Dask cluster
(:func:`blindsearch.parallel.iter_tasks`), stores each record as it finishes
(:mod:`blindsearch.evaluate.runner`) and writes the report
(:mod:`blindsearch.evaluate.report`). Layout::

    DIR/plan.json            the configuration and its digest (what --resume checks)
    DIR/runs/<experiment>/<config>/<index>.json   one record per run, written as it ends
    DIR/report.json          every number (see report.py), the configuration, provenance
    DIR/report.md            the report, readable on its own, with the figures:
    DIR/distance.png, DIR/uncertainty.png, DIR/trajectories.png, DIR/teleport.png
    DIR/config.json          the resolved configuration, software versions, commit
    DIR/evaluation.rrd       (the command line's) Rerun recording of every run's path
                             (blindsearch.viz.evaluation_view; open with ``rerun``)

Reading the whole directory back needs no pickle: everything is JSON and PNG.
"""

from __future__ import annotations

import json
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from blindsearch.errors import BadInput
from blindsearch.evaluate.plan import (
    EXPERIMENTS,
    PAPER_PLACES,
    EvaluationConfig,
    build_tasks,
)
from blindsearch.evaluate.report import build_report, headline_table
from blindsearch.evaluate.runner import RunStore, run_task

__all__ = ["EXPERIMENTS", "PAPER_PLACES", "EvaluationConfig", "RunStore", "build_tasks",
           "evaluate", "headline_table", "run_task"]


def _model_info(path: str | Path, policy: Any) -> dict[str, Any]:
    return {"path": str(path), "n_components": int(policy.n_components),
            "u_feature": policy.u_feature, "u_bounds": [float(v) for v in policy.u_bounds],
            "provenance": policy.provenance}


def _load(path: str | Path | None, option: str) -> Any:
    from blindsearch.control.rollout import load_policy

    if path is None:
        return None
    if not Path(path).exists():
        raise BadInput("no such model", path=str(path), where=option)
    return load_policy(path)


def _check_resume(out: Path, config: EvaluationConfig, models: dict[str, Any]) -> None:
    """On ``--resume``: the directory's plan must be this configuration's."""
    plan = out / "plan.json"
    try:
        old = json.loads(plan.read_text())
    except (OSError, ValueError):
        raise BadInput("cannot read the evaluation's plan.json to resume it",
                       path=str(plan)) from None
    if old.get("digest") == config.digest() and old.get("models") == models:
        return
    was = old.get("config", {})
    diff = sorted(k for k in set(was) | set(config.to_dict())
                  if was.get(k) != config.to_dict().get(k))
    if old.get("models") != models:
        diff.append("model")
    raise BadInput("--resume with a different configuration than the evaluation in it "
                   f"(differs in: {', '.join(diff) or 'the plan'})", path=str(out))


def evaluate(model: str | Path, out: str | Path, config: EvaluationConfig | None = None, *,
             reference_model: str | Path | None = None, workers: int | None = None,
             cluster: str | None = None, resume: bool = False,
             show_progress: bool | None = None, command: str | None = None,
             model_name: str | None = None,
             demonstrations: str | Path | None = None) -> dict[str, Any]:
    """Run (or complete) an evaluation of ``model`` into ``out`` and return its report.

    Parameters
    ----------
    model : path
        The policy (a model directory, or one of the authors' folders).
    out : path
        The evaluation directory. A new one is created; one that holds an evaluation is
        completed with ``resume=True`` and refused without it (it may hold hours of runs).
    config : EvaluationConfig
        What to run (default: the paper's sizes, :class:`EvaluationConfig`'s defaults).
    reference_model : path, optional
        The authors' model: adds configuration ``gmr-reference`` (sets ``config.reference``).
    workers : int, optional
        Local worker processes (default: every core); ignored with ``cluster``.
    cluster : str, optional
        A Dask distributed scheduler address (``tcp://host:port``) to run the runs on.
    resume : bool
        Complete the evaluation in ``out``: only runs without a record are run.
    command : str, optional
        The command line, quoted in the report (default: this process's ``sys.argv``).
    model_name : str, optional
        How the report names the model (default: ``model`` as given).
    demonstrations : path, optional
        A dataset whose demonstrations the trajectory figure shows above the policy's
        (Figure 6: up to 10 a start region).
    """
    from dataclasses import replace

    from blindsearch.evaluate import report as rp
    from blindsearch.outputs import write_config, write_json
    from blindsearch.parallel import iter_tasks, resolve_workers
    from blindsearch.progress import progress
    from blindsearch.provenance import git_commit, software_versions

    t0 = time.time()
    config = config or EvaluationConfig()
    if reference_model is not None and not config.reference:
        config = replace(config, reference=True)
    if config.reference and reference_model is None:
        raise BadInput("the configuration asks for the reference model but none was given",
                       where="option --reference-model")
    demos = None
    if demonstrations is not None:
        demos = rp.demonstration_paths(demonstrations)  # BadInput on a bad dataset, early
    policy = _load(model, "MODEL")
    ref = _load(reference_model, "option --reference-model")
    if policy is None:
        raise BadInput("a model is needed", where="MODEL")
    models = {"model": str(Path(model).resolve()),
              "reference": None if ref is None else str(Path(reference_model).resolve())}
    if cluster is not None:  # unreachable: say so before anything is written
        from blindsearch.parallel import dask_client

        dask_client(cluster).close()
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise BadInput("exists and is not a directory", path=str(out), where="option --out")
    holds = (out / "plan.json").exists()
    if holds and not resume:
        raise BadInput("holds an evaluation already: pass --resume to complete it, or "
                       "choose another --out", path=str(out))
    if out.exists() and not holds and any(out.iterdir()):
        raise BadInput("is not empty and holds no evaluation", path=str(out),
                       where="option --out")
    if holds:
        _check_resume(out, config, models)
    else:
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "plan.json", {"config": config.to_dict(), "digest": config.digest(),
                                       "models": models})
    tasks = build_tasks(config)
    store = RunStore(out)
    todo = store.missing(tasks)
    shared = {"config": config.to_dict(), "models": models}
    n_done = len(tasks) - len(todo)
    if n_done and show_progress is not False:
        print(f"evaluate: resuming: {n_done} of {len(tasks)} runs already done",
              file=sys.stderr)
    for _, rec in progress(iter_tasks(run_task, [(t, shared) for t in todo], workers=workers,
                                      cluster=cluster),
                           total=len(todo), desc="evaluate", enabled=show_progress):
        store.put(rec)
    records = store.records(tasks)
    versions = {**software_versions(), "git_commit": git_commit()}
    report = build_report(config, records, _model_info(model_name or model, policy),
                          versions)
    from blindsearch.scene import Scene

    scene = Scene.from_dict(config.scene)
    figures = {"Distance to the goal, sorted (Figure 7, left)": "distance.png",
               "Uncertainty over time (Figure 7, right)": "uncertainty.png",
               "Trajectories from each start region (Figure 6)": "trajectories.png"}
    rp.plot_distances(report, records, out / "distance.png")
    rp.plot_u(report, out / "uncertainty.png")
    rp.plot_trajectories(report, records, scene, out / "trajectories.png", demos)
    report["demonstrations"] = None if demonstrations is None else str(demonstrations)
    if report["teleport"]:
        rp.plot_teleport(report, out / "teleport.png")
        figures["False beliefs: recovered and found per place"] = "teleport.png"
    command = command or "blindsearch " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    report["run"] = {"command": command, "wall_s": round(time.time() - t0, 1),
                     "runs": len(tasks), "runs_this_time": len(todo), "resumed": n_done > 0,
                     "cluster": cluster, "workers": None if cluster else
                     resolve_workers(workers), "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                         time.gmtime()),
                     "run_wall_s": round(sum(r["wall_time"] for r in records), 1)}
    rp.write_markdown(report, out / "report.md", figures, command)
    write_json(out / "report.json", report)
    write_config(out, {"command": "evaluate", "config": config.to_dict(), "models": models,
                       "workers": report["run"]["workers"], "cluster": cluster})
    return report
