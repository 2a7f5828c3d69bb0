"""The README's results table: every controller from the same starts on the simulated WAM.

Runs ``blindsearch rollout``'s function (:func:`blindsearch.control.run_rollouts`) once per
configuration, with the same seed, so run i of every configuration starts from the same
point (the scene's start regions in turn: front, left, right, above), and prints one
markdown table: successes per region, all of them with the Wilson 95 % interval
(``blindsearch.stats.success_interval``), the median path length and time of the runs
that reached the block, and how often the reflexes started per run.

Usage::

    python benchmarks/closed_loop_table.py [--model data/policy_model] [--runs 40]
        [--seed 1] [--workers 2] [--out DIR] [--configs gmr,gmr:none,hybrid,greedy,greedy:all]

A configuration is ``CONTROLLER[:REFLEXES]`` with REFLEXES as ``rollout --reflexes`` takes
it, names joined by ``+`` instead of commas (``default`` when omitted). The rollout
directories are kept under ``--out``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd

from blindsearch.control import run_rollouts
from blindsearch.control.reflexes import reflex_names
from blindsearch.scene import Scene
from blindsearch.stats import success_interval

HERE = Path(__file__).resolve().parent
DEFAULT_CONFIGS = "gmr,gmr:none,hybrid,greedy,greedy:all,infogain"


def row(name: str, reflexes: list[str], table: pd.DataFrame, regions: list[str]) -> str:
    ok = table["reached"].astype(bool)
    at = {r: table["start_region"] == r for r in regions}
    cells = [f"{int(ok[at[r]].sum())}/{int(at[r].sum())}" for r in regions]
    k, n = int(ok.sum()), len(table)
    lo, hi = success_interval(k, n)
    path = table.loc[ok, "path_length"].median()
    t = table.loc[ok, "time"].median()
    acts = [f"{r} {table[f'reflex_{r}_activations'].mean():.1f}" for r in reflexes
            if f"reflex_{r}_activations" in table]
    return (f"| {name} | {', '.join(reflexes) or 'none'} | " + " | ".join(cells)
            + f" | **{k}/{n}** ({100 * lo:.0f}-{100 * hi:.0f} %) | {path:.2f} | "
            f"{t:.1f} | {', '.join(acts) or '-'} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=str(HERE.parent / "data" / "policy_model"))
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--arm", default="wam")
    ap.add_argument("--out", type=Path, default=Path("closed-loop-table"))
    ap.add_argument("--configs", default=DEFAULT_CONFIGS)
    args = ap.parse_args()
    scene = Scene.default()
    regions = [r.name for r in scene.start_regions]
    lines = ["| controller | reflexes | " + " | ".join(regions)
             + " | all (Wilson 95 %) | median path (m) | median time (s) | reflex starts a run |",
             "|---|---|" + "---|" * len(regions) + "---|---|---|---|"]
    t0 = time.time()
    for cfg in args.configs.split(","):
        controller, _, spec = cfg.partition(":")
        names = reflex_names((spec or "default").replace("+", ","), controller)
        table = run_rollouts(args.model, controller, args.runs,
                             args.out / cfg.replace(":", "-").replace("+", "-"), scene=scene,
                             seed=args.seed, workers=args.workers, arm=args.arm,
                             controller_params={"reflexes": names})
        lines.append(row(controller, names, table, regions))
        print(lines[-1], flush=True)
    print()
    print(f"{args.runs} runs a configuration ({args.runs // len(regions)} a region), seed "
          f"{args.seed}, arm {args.arm}, model {args.model}, {time.time() - t0:.0f} s wall "
          f"on {args.workers} workers")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
