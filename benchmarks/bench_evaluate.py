"""The evaluation harness's overhead: ``blindsearch evaluate`` on 2 local workers against
the same runs split by hand over two processes.

Both sides run the same tasks (:func:`blindsearch.evaluate.build_tasks` of one
configuration: ``--controllers`` from ``--runs`` uniform starts, nothing else), with the
same :func:`blindsearch.evaluate.run_task`. "By hand" is two ``python -c`` processes, each
looping over its half (even / odd task indices) with one BLAS thread and nothing written;
the harness adds worker processes, a record written per run, the report, figures and
JSON. Interleaved: hand, harness, hand, harness (``--repeats``); reported: each wall time
and the ratio harness / hand (the bar: at most 1.2).

    python benchmarks/bench_evaluate.py [--runs 250] [--controllers greedy,gmr]
        [--time-budget 10] [--arm wam] [--repeats 1]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
MODEL = HERE.parent / "data" / "policy_model"

HAND = """
import json, sys
from threadpoolctl import threadpool_limits
from blindsearch.evaluate import EvaluationConfig, build_tasks, run_task
cfg = EvaluationConfig.from_dict(json.loads(sys.argv[1]))
part = int(sys.argv[2])
shared = {"config": cfg.to_dict(), "models": {"model": sys.argv[3], "reference": None}}
with threadpool_limits(1):
    for t in build_tasks(cfg)[part::2]:
        run_task(t, shared)
"""


def by_hand(config) -> float:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    arg = json.dumps(config.to_dict())
    t0 = time.perf_counter()
    procs = [subprocess.Popen([sys.executable, "-c", HAND, arg, str(k), str(MODEL)], env=env)
             for k in (0, 1)]
    for p in procs:
        if p.wait() != 0:
            raise SystemExit("a by-hand process failed")
    return time.perf_counter() - t0


def harness(config) -> float:
    from blindsearch.evaluate import evaluate

    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        evaluate(MODEL, Path(d) / "e", config, workers=2, show_progress=False,
                 command="bench_evaluate")
        return time.perf_counter() - t0


def main() -> None:
    from blindsearch.evaluate import EvaluationConfig

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=250)
    ap.add_argument("--controllers", default="greedy,gmr")
    ap.add_argument("--time-budget", type=float, default=10.0)
    ap.add_argument("--arm", default="wam")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    config = EvaluationConfig(controllers=tuple(args.controllers.split(",")), runs=args.runs,
                              region_runs=0, ablation_runs=0, teleport_runs=0,
                              random_places=0, arm=args.arm, seed=args.seed,
                              time_budget=args.time_budget)
    n = args.runs * len(config.controllers)
    hand, ours = [], []
    for _ in range(args.repeats):
        hand.append(by_hand(config))
        ours.append(harness(config))
        print(f"by hand {hand[-1]:.1f} s, evaluate {ours[-1]:.1f} s", flush=True)
    ratio = min(ours) / min(hand)
    print(f"{n} runs ({args.controllers}, {args.arm}, {args.time_budget:g} s budget) on 2 "
          f"processes: by hand {min(hand):.1f} s, evaluate --workers 2 {min(ours):.1f} s; "
          f"ratio {ratio:.3f} (bar <= 1.2: {'met' if ratio <= 1.2 else 'NOT met'})")


if __name__ == "__main__":
    main()
