"""False beliefs on the WAM: the paper's teleport experiment, with the learned policy.

Each run starts above the table with a perfect belief; at 4 s the true fingertip is moved
(the filter is not told) to one of the paper's four places (the middle of the table in the
air, and near three of its corners) or to a random place over or beside the table (uniform
over the feasible workspace above the table top's height). Places and random places are
``blindsearch evaluate``'s (:mod:`blindsearch.evaluate.plan`, seed 0). The search must find
the block within the time budget (120 s simulated, the rollout default). Every run is
``blindsearch rollout MODEL --controller gmr --start-region above --belief-init perfect
--teleport-at 4 --teleport=P`` with its defaults (reflexes, 1000 particles, belief at 50
Hz); the paper's places run ``--runs`` each (one command, seed 1 + place index), the random
places one run each (seed 100 + i). Reported per place: runs, goal found, the Wilson 95 %
interval, the median time to the goal; over all runs the same, and every failure with its
recorded cause (``failure``, ``lost_place``) and end point. The issue's bar: the goal found
in at least 98 % of runs.

    python benchmarks/teleport_study.py [--model data/policy_model] [--runs 50] [--random 20]
        [--workers 2] [--out DIR] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pandas as pd

from blindsearch.evaluate.plan import PAPER_PLACES, random_places
from blindsearch.provenance import stamp
from blindsearch.scene import Scene
from blindsearch.stats import success_interval

HERE = Path(__file__).resolve().parent


def rollout(model: str, place, runs: int, seed: int, workers: int, out: Path) -> pd.DataFrame:
    cmd = [sys.executable, "-m", "blindsearch", "rollout", model, "--controller", "gmr",
           "--start-region", "above", "--belief-init", "perfect", "--teleport-at", "4",
           f"--teleport={place[0]:.4f},{place[1]:.4f},{place[2]:.4f}", "--runs", str(runs),
           "--workers", str(workers), "--seed", str(seed), "--out", str(out)]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    subprocess.run(cmd, check=True, capture_output=True, env=env)
    return pd.read_parquet(out / "summary.parquet")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=str(HERE.parent / "data" / "policy_model"))
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--random", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("teleport-study"))
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    t0 = time.time()
    tables = []
    for i, (name, p) in enumerate(PAPER_PLACES.items()):
        t = rollout(args.model, p, args.runs, 1 + i, args.workers, args.out / f"paper{i}")
        tables.append(t.assign(place=name))
    rand = random_places(Scene.default(), args.random, 0)
    with ThreadPoolExecutor(max_workers=max(args.workers, 1)) as ex:
        futs = [ex.submit(rollout, args.model, p, 1, 100 + i, 1, args.out / f"random{i:02d}")
                for i, p in enumerate(rand)]
        for i, f in enumerate(futs):
            tables.append(f.result().assign(place="random", place_index=i))
    df = pd.concat(tables, ignore_index=True)
    df.to_parquet(args.out / "study.parquet")
    rows = []
    for name in [*PAPER_PLACES, "random"]:
        d = df[df["place"] == name]
        found = int(d["reached"].sum())
        lo, hi = success_interval(found, len(d))
        rows.append({"place": name, "runs": len(d), "found": found, "found_ci95": [lo, hi],
                     "recovered": int(d["recovered"].fillna(False).astype(bool).sum()),
                     "time_median_s": float(d.loc[d["reached"], "time"].median())})
    found, n = int(df["reached"].sum()), len(df)
    lo, hi = success_interval(found, n)
    total = {"runs": n, "found": found, "found_ci95": [lo, hi], "bar_98": found / n >= 0.98}
    fails = df[~df["reached"].astype(bool)][
        ["place", "run", "failure", "lost_place", "end_x", "end_y", "end_z", "reinits",
         "teleport_target_x", "teleport_target_y", "teleport_target_z"]]
    out = stamp({"places": rows, "total": total, "failures": fails.to_dict("records"),
                 "wall_s": round(time.time() - t0, 1), "model": args.model})
    (args.out / "study.json").write_text(json.dumps(out, indent=1, default=str))
    if args.json:
        print(json.dumps(out, indent=1, default=str))
        return
    print("| teleport to | runs | goal found | Wilson 95 % | median time to goal (s) |")
    print("|---|---|---|---|---|")
    for r in rows + [{"place": "**all**", **total, "time_median_s": float(
            df.loc[df["reached"], "time"].median())}]:
        print(f"| {r['place']} | {r['runs']} | {r['found']} | {100 * r['found_ci95'][0]:.1f}-"
              f"{100 * r['found_ci95'][1]:.1f} % | {r['time_median_s']:.1f} |")
    print("\nfailures:")
    print(fails.to_string(index=False) if len(fails) else "none")
    print(f"\n{out['wall_s']} s, commit {out['git_commit']}")


if __name__ == "__main__":
    main()
