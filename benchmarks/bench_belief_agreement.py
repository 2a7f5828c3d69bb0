"""Agreement of our belief GMM with the scikit-learn reference over whole searches.

bench_belief_step.py times one step in five hand-picked phases; this one asks how often
our step's summary agrees with the reference's, over every ``--every``-th step of the
same scripted search on the default scene from several seeds. Per snapshot: our step
(predict, update, resample/move, belief GMM, entropy) and the reference step from the
same state and random stream (systematic resampling to an unweighted set,
``sklearn.cluster.MeanShift`` with seeds at every particle, flat kernel of radius
sqrt(7) x bandwidth, then ``GaussianMixture`` from its centres with the same covariance
floor, the same entropy bounds), and the reference again resampled with another offset.

The tolerances are the issue's: every heavy (>= 5 %) reference mode within half a
bandwidth of one of ours, and |U - U_ref| < 0.05 nats. A snapshot counts as
*reproducible* when the reference meets the same tolerances against itself; where it
does not (a belief still spread through the air or over the table, whose kernel density
has a bump every few centimetres), no summary can agree with it more closely than it
agrees with itself, and the table reports the distances instead.

    python benchmarks/bench_belief_agreement.py [--seeds 0 1 2] [--every 25]
        [--gmm '{"outlier_factor": null}']   # belief-GMM settings to compare
"""

from __future__ import annotations

import argparse
import copy
import functools
import json
import os
import sys
import time

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_belief_step import _path, reference_step  # noqa: E402

import blindsearch.belief.tracker as tracker_module  # noqa: E402
from blindsearch.belief import BeliefTracker  # noqa: E402
from blindsearch.belief.gmm import fit_belief_mixture  # noqa: E402
from blindsearch.scene import Scene  # noqa: E402


def _mode_dist(heavy: np.ndarray, means: np.ndarray) -> float:
    return max(float(np.min(np.linalg.norm(means - m, axis=1))) for m in heavy)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--every", type=int, default=25)
    ap.add_argument("--gmm", default="{}", help="JSON: fit_belief_mixture settings")
    args = ap.parse_args()
    gmm = json.loads(args.gmm)
    if gmm:  # the tracker's own settings, overridden
        tracker_module.fit_belief_mixture = functools.partial(_fit_with, overrides=gmm)
    scene = Scene.default()
    path = _path()
    sens = scene.sensation(path)
    rows = []
    t0 = time.perf_counter()
    with threadpool_limits(1):
        for seed in args.seeds:
            tr = BeliefTracker(scene, 1000, np.random.default_rng(seed),
                               init=scene.start_region("above"))
            radius = float(np.sqrt(7.0)) * tr.bandwidth
            half = tr.bandwidth / 2
            for i in range(1, len(path)):
                d, z = path[i] - path[i - 1], sens[i]
                if i % args.every == 0:
                    ours = copy.deepcopy(tr).step(d, z)
                    w_r, mu_r, u_r, _ = reference_step(copy.deepcopy(tr), d, z, radius,
                                                       tr.covariance_floor, False)
                    w_s, mu_s, u_s, _ = reference_step(
                        copy.deepcopy(tr), d, z, radius, tr.covariance_floor, False,
                        resample_rng=np.random.default_rng(10_000 + i))
                    heavy = mu_r[w_r >= 0.05]
                    md = _mode_dist(heavy, ours.means[:ours.n_modes])
                    md_self = _mode_dist(heavy, mu_s)
                    rows.append({
                        "seed": seed, "step": i, "sensation": int(np.argmax(z)),
                        "modes": ours.n_modes, "components": len(ours.weights),
                        "modes_ref": len(w_r), "U": round(ours.U, 3),
                        "U_ref": round(u_r, 3),
                        "dU": round(abs(ours.U - u_r), 3), "dU_self": round(abs(u_s - u_r), 3),
                        "mode_cm": round(100 * md, 2), "mode_self_cm": round(100 * md_self, 2),
                        "agree": bool(md <= half and abs(ours.U - u_r) < 0.05),
                        "reproducible": bool(md_self <= half and abs(u_s - u_r) < 0.05)})
                tr.step(d, z)
    rep = [r for r in rows if r["reproducible"]]
    diffuse = [r for r in rows if not r["reproducible"]]

    def stats(rs, key):
        v = np.array([r[key] for r in rs]) if rs else np.zeros(1)
        return {"median": round(float(np.median(v)), 3),
                "p90": round(float(np.quantile(v, 0.9)), 3), "max": round(float(v.max()), 3)}

    out = {
        "gmm": gmm, "seeds": args.seeds, "every": args.every, "snapshots": len(rows),
        "wall_s": round(time.perf_counter() - t0, 1),
        "reproducible": {"n": len(rep), "agree": sum(r["agree"] for r in rep),
                         "dU": stats(rep, "dU"), "mode_cm": stats(rep, "mode_cm")},
        "not_reproducible": {"n": len(diffuse), "agree": sum(r["agree"] for r in diffuse),
                             "dU": stats(diffuse, "dU"), "dU_self": stats(diffuse, "dU_self"),
                             "mode_cm": stats(diffuse, "mode_cm"),
                             "mode_self_cm": stats(diffuse, "mode_self_cm")},
        "disagreements_where_reproducible": [r for r in rep if not r["agree"]],
        "rows": rows,
    }
    print(json.dumps(out, indent=1))


def _fit_with(*a, overrides: dict, **k):
    k.update(overrides)
    return fit_belief_mixture(*a, **k)


if __name__ == "__main__":
    main()
