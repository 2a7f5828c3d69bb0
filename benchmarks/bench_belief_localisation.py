"""Localisation from a broad prior: scripted searches into a corner, 200 seeds a prior.

Each run: a start drawn in a start region (the regions in turn), straight down onto the
table, to an edge (which one, and which of the two ways to the corner, at random), along it
into the corner, a pause of 10 frames, keeping clear of the goal block (`scripted_path`);
1 cm a frame at 50 Hz, the tracked-hand motion model
(`BeliefTracker` defaults, 1000 particles). The belief starts uniform over the workspace
("workspace") or over the run's own start region (one row per region). Reported: the
fraction of runs whose x̂ is within 2 cm of the hand at the end of the pause (the issue's
bar: at least 99 % for every prior), with its Wilson 95 % interval, beside the same runs from the
workspace prior with the regeneration switched off (``regenerate_threshold=0``: the filter
as it was before it, bit for bit).

    python benchmarks/bench_belief_localisation.py [--seeds 200] [--workers 2] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from blindsearch.belief import BeliefTracker  # noqa: E402
from blindsearch.belief.scripted import scripted_path  # noqa: E402
from blindsearch.parallel import map_tasks  # noqa: E402
from blindsearch.provenance import stamp  # noqa: E402
from blindsearch.scene import Scene  # noqa: E402
from blindsearch.stats import success_interval  # noqa: E402

STEP, DT = 0.01, 0.02


def run(prior: str, seed: int, regenerate: bool) -> float:
    """Distance (m) between x̂ and the hand at the end of the corner pause."""
    scene = Scene.default()
    rng = np.random.default_rng([seed, 7])  # the path: the same for both filters
    region = scene.start_regions[seed % len(scene.start_regions)]
    start = region.sample(1, rng)[0]
    path = scripted_path(scene, start, rng, step=STEP, until_corner=True)
    init = None if prior == "workspace" else region
    params = {} if regenerate else {"regenerate_threshold": 0.0}
    tr = BeliefTracker(scene, 1000, np.random.default_rng(seed), init=init, dt=DT, **params)
    sens = scene.sensation(path)
    s = tr.step(np.zeros(3), sens[0], noise_std=0.0)
    for i in range(1, len(path)):
        s = tr.step(path[i] - path[i - 1], sens[i])
    return float(np.linalg.norm(s.x_hat - path[-1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args()
    scene = Scene.default()
    priors = ["workspace"] + [f"region:{r.name}" for r in scene.start_regions]
    rows = []
    t0 = time.time()
    for regenerate in (True, False):
        for prior in priors if regenerate else priors[:1]:
            if prior == "workspace":
                seeds = list(range(args.seeds))  # the regions in turn (seed % 4)
            else:  # the seeds that start in this region, as many as for the workspace
                k = priors.index(prior) - 1
                seeds = [k + len(scene.start_regions) * i for i in range(args.seeds)]
            err = np.array(map_tasks(run, [(prior, s, regenerate) for s in seeds],
                                     workers=args.workers, desc=prior))
            ok = int(np.sum(err < 0.02))
            lo, hi = success_interval(ok, len(err))
            rows.append({"filter": "default" if regenerate else "no regeneration",
                         "prior": prior, "runs": len(err), "within_2cm": ok,
                         "rate": ok / len(err), "ci95": [lo, hi],
                         "median_cm": float(np.median(err) * 100),
                         "worst_cm": float(err.max() * 100),
                         "bar_99": bool(ok / len(err) >= 0.99)})
    out = stamp({"rows": rows, "wall_s": round(time.time() - t0, 1)})
    if args.json:
        print(json.dumps(out, indent=1))
        return
    print("| filter | prior | runs | x̂ within 2 cm | Wilson 95 % | median cm | worst cm "
          "| >= 99 % |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['filter']} | {r['prior']} | {r['runs']} | {r['within_2cm']} "
              f"({100 * r['rate']:.1f} %) | {100 * r['ci95'][0]:.1f}-{100 * r['ci95'][1]:.1f} % "
              f"| {r['median_cm']:.2f} | {r['worst_cm']:.1f} | "
              f"{'met' if r['bar_99'] else 'NOT met'} |")
    print(f"\n{out['wall_s']} s, blindsearch {out.get('blindsearch_version')}, "
          f"commit {out.get('git_commit')}")


if __name__ == "__main__":
    main()
