"""The learned policy when the belief is right: from a perfect belief on the table top.

Isolates the policy from the belief. Each run starts 1 cm above the table top, uniform over
it (2 cm in from the rim), with a perfect belief (every particle within 1 mm of the tip;
``run_episode(init="perfect")``), no teleport, and must touch the goal block within the
time budget. The filter runs as in any run, so the belief stays (nearly) right and U sits
near the model's floor: what a teleport run is once the belief has come back, where the
"wandering" failures (a limit cycle of the policy along an edge) happen. Every model runs
from the same starts with the same random streams (paired): run i of each model starts at
start i (drawn from ``SeedSequence([seed, 1])``, row i) on the stream
``SeedSequence(seed).spawn(runs)[i]``.

Reported per model: goal reached, the Wilson 95 % interval, the median time of the runs
that reached, the failures by cause; against the first model, the exact McNemar test of
the paired outcomes (:func:`blindsearch.stats.compare_success`). ``study.json`` (every run,
the resolved configuration, provenance) is written under ``--out``.

    python benchmarks/localised_study.py MODEL [MODEL ...] [--settle-steps S[,S ...]]
        [--runs 50] [--budget 60] [--arm point] [--seed 0] [--workers 2] [--out DIR]

``--settle-steps`` gives each model's filter its ``settle_steps`` (one value for all, or one
per model; default the filter's, 3): a model is best run with the filter it was
reconstructed with.
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def table_starts(scene: Any, runs: int, seed: int, inset: float = 0.02,
                 height: float = 0.01) -> np.ndarray:
    """(runs, 3) starts uniform over the table top, ``inset`` in from the rim, ``height``
    above it."""
    # Its own root, apart from the runs' streams (SeedSequence(seed).spawn), and one row a
    # run: a longer study starts with a shorter one's starts.
    rng = np.random.default_rng(np.random.SeedSequence([seed, 1]))
    t = scene.table
    lo = np.asarray(t.center[:2]) - np.asarray(t.half[:2]) + inset
    hi = np.asarray(t.center[:2]) + np.asarray(t.half[:2]) - inset
    xy = rng.uniform(lo, hi, size=(runs, 2))
    return np.column_stack([xy, np.full(runs, scene.table_top + height)])


def one_run(model_dir: str, settle: int, start: list[float], seed: list[int], arm: str,
            budget: float) -> dict[str, Any]:
    """One run (in a worker process): the record kept in study.json."""
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    from blindsearch.control.controllers import make_controller
    from blindsearch.control.loop import run_episode
    from blindsearch.models import load
    from blindsearch.scene import Scene

    scene = Scene.default()
    ctrl = make_controller("gmr", model=load(model_dir), scene=scene)
    rng = np.random.default_rng(np.random.SeedSequence(seed[0], spawn_key=tuple(seed[1:])))
    t0 = time.process_time()
    res = run_episode(ctrl, scene, np.asarray(start), rng, arm=arm, init="perfect",
                      time_budget=budget,
                      tracker_params={"settle_steps": settle})
    s = res.summary
    return {"reached": bool(s["reached"]), "time": float(s["time"]),
            "distance": float(s["path_length"]), "failure": s["failure"],
            "final_error": float(s["final_error"]), "end": [float(v) for v in s["end"]],
            "cpu_s": time.process_time() - t0}


def main() -> None:
    from joblib import Parallel, delayed

    from blindsearch.belief.filter import DEFAULT_SETTLE_STEPS
    from blindsearch.outputs import write_json
    from blindsearch.provenance import stamp
    from blindsearch.scene import Scene
    from blindsearch.stats import compare_success, success_interval

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="+", help="policy model directories")
    ap.add_argument("--settle-steps", default=str(DEFAULT_SETTLE_STEPS),
                    help="the filter's settle_steps: one value, or one per model")
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--budget", type=float, default=60.0, help="simulated seconds a run")
    ap.add_argument("--arm", choices=("point", "wam"), default="point")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("localised-study"))
    a = ap.parse_args()
    settle = [int(v) for v in a.settle_steps.split(",")]
    if len(settle) == 1:
        settle *= len(a.models)
    if len(settle) != len(a.models):
        ap.error(f"--settle-steps: {len(settle)} values for {len(a.models)} models")
    starts = table_starts(Scene.default(), a.runs, a.seed)
    seeds = [[a.seed, i] for i in range(a.runs)]
    t0 = time.time()
    # Run i of every model back to back, so a partial machine load hits them alike.
    jobs = [(j, i) for i in range(a.runs) for j in range(len(a.models))]
    # joblib's progress lines on a terminal, quiet otherwise.
    recs = Parallel(n_jobs=a.workers, verbose=5 if sys.stderr.isatty() else 0)(
        delayed(one_run)(a.models[j], settle[j], starts[i].tolist(), seeds[i], a.arm,
                         a.budget) for j, i in jobs)
    runs: list[list[dict[str, Any]]] = [[] for _ in a.models]
    for (j, i), r in sorted(zip(jobs, recs, strict=True), key=lambda jr: jr[0]):
        runs[j].append({"run": i, "start": starts[i].tolist(), **r})
    print("| model | settle_steps | reached | Wilson 95 % | median time (s) | failures | "
          "against the first: only it / only this, McNemar p |")
    print("|---|---|---|---|---|---|---|")
    summary = []
    first = [r["reached"] for r in runs[0]]
    for j, (m, s) in enumerate(zip(a.models, settle, strict=True)):
        ok = [r["reached"] for r in runs[j]]
        k = int(sum(ok))
        lo, hi = success_interval(k, a.runs)
        times = [r["time"] for r in runs[j] if r["reached"]]
        fails = dict(collections.Counter(r["failure"] for r in runs[j] if not r["reached"]))
        cmp = compare_success(first, ok) if j else None
        summary.append({"model": m, "settle_steps": s, "reached": k, "runs": a.runs,
                        "ci95": [lo, hi], "median_time_s": float(np.median(times))
                        if times else None, "failures": fails, "against_first": cmp})
        vs = (f"{cmp['discordant'][0]} / {cmp['discordant'][1]}, p = {cmp['p_mcnemar']:.2g}"
              if cmp else "")
        med = f"{np.median(times):.1f}" if times else "-"
        print(f"| {m} | {s} | {k}/{a.runs} | {100 * lo:.0f}-{100 * hi:.0f} % | {med} | "
              f"{fails or 'none'} | {vs} |")
    config = {"models": a.models, "settle_steps": settle, "runs": a.runs, "budget": a.budget,
              "arm": a.arm, "seed": a.seed, "workers": a.workers}
    out = stamp({"config": config, "summary": summary, "runs": runs,
                 "wall_s": round(time.time() - t0, 1)})
    a.out.mkdir(parents=True, exist_ok=True)
    write_json(a.out / "study.json", out)
    print(f"\n{out['wall_s']} s, commit {out['git_commit']}; wrote {a.out / 'study.json'}")


if __name__ == "__main__":
    main()
