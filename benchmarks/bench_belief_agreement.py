"""Agreement of our belief GMM with the scikit-learn reference over whole searches.

bench_belief_step.py times one step in five hand-picked phases; this one asks how often
our step's summary agrees with the reference's, over every ``--every``-th step of the
same scripted search on the default scene from several seeds. Per snapshot: our step
(predict, update, resample/move, belief GMM, entropy) and ``--ref-draws`` reference steps
from the same state (systematic resampling to an unweighted set, the first on the
filter's own random stream, the others with other offsets and with ``GaussianMixture``'s
k-means start from another ``random_state``; ``sklearn.cluster.MeanShift``
with seeds at every particle, flat kernel of radius sqrt(7) x bandwidth, then
``GaussianMixture`` from its centres with the same covariance floor, the same entropy
bounds).

The tolerances are the issue's: every heavy (>= 5 %) reference mode within half a
bandwidth of one of ours, and |U - U_ref| < 0.05 nats. The reference is itself random
(the resampling, and GaussianMixture's k-means start), so two numbers are reported side
by side: how often ours meets the tolerances against a reference draw, and how often one
reference draw meets them against another (every ordered pair): no summary can be
expected to agree with the reference more often than the reference agrees with itself.
A snapshot is also called *reproducible* when draw 1 agrees with draw 0 (the earlier
reports' split).

    python benchmarks/bench_belief_agreement.py [--seeds 0 1 2] [--every 25]
        [--ref-draws 5] [--workers 2]
        [--gmm '{"kernel": "gaussian", "n_em_iter": 7}']   # belief-GMM settings to compare
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_belief_step import _path, reference_step  # noqa: E402

from blindsearch.belief import BeliefTracker  # noqa: E402
from blindsearch.scene import Scene  # noqa: E402


def _mode_dist(heavy: np.ndarray, means: np.ndarray) -> float:
    return max(float(np.min(np.linalg.norm(means - m, axis=1))) for m in heavy)


def _agrees(summary, ref, half: float) -> tuple[bool, float, float]:
    """Does ``summary`` (weights, means, U) meet the tolerances against reference ``ref``:
    every heavy (>= 5 %) reference component within ``half`` of one of its means, and
    abs(dU) < 0.05? Also the distance and abs(dU)."""
    w_r, mu_r, u_r = ref
    md = _mode_dist(mu_r[w_r >= 0.05], summary[1])
    du = abs(summary[2] - u_r)
    return bool(md <= half and du < 0.05), md, du


def _snapshots(seed: int, every: int, n_draws: int, gmm: dict) -> list[dict]:
    """Every ``every``-th step of the scripted search from one seed: our step and
    ``n_draws`` reference steps from the same state (the first on the filter's own random
    stream, the others resampled with other offsets)."""
    scene = Scene.default()
    path = _path()
    sens = scene.sensation(path)
    rows = []
    with threadpool_limits(1):
        tr = BeliefTracker(scene, 1000, np.random.default_rng(seed),
                           init=scene.start_region("above"), gmm=gmm)
        radius = float(np.sqrt(7.0)) * tr.bandwidth
        half = tr.bandwidth / 2
        for i in range(1, len(path)):
            d, z = path[i] - path[i - 1], sens[i]
            if i % every == 0:
                o = copy.deepcopy(tr).step(d, z)
                ours = (o.weights[:o.n_modes], o.means[:o.n_modes], o.U)
                refs = []
                for j in range(n_draws):
                    # Draw j: another resampling offset and GaussianMixture's k-means
                    # started from random_state j (draw 0: the filter's own stream, 0).
                    rr = None if j == 0 else np.random.default_rng(10_000 * j + i)
                    w_r, mu_r, u_r, _ = reference_step(copy.deepcopy(tr), d, z, radius,
                                                       tr.covariance_floor, False,
                                                       resample_rng=rr, random_state=j)
                    refs.append((w_r, mu_r, u_r))
                vs = [_agrees(ours, r, half) for r in refs]
                pairs = [_agrees(a, b, half)[0] for ia, a in enumerate(refs)
                         for ib, b in enumerate(refs) if ia != ib]
                first = _agrees(refs[1], refs[0], half)
                rows.append({
                    "seed": seed, "step": i, "sensation": int(np.argmax(z)),
                    "modes": o.n_modes, "components": len(o.weights),
                    "modes_ref": len(refs[0][0]), "U": round(o.U, 3),
                    "U_ref": round(refs[0][2], 3),
                    "dU": round(vs[0][2], 3), "mode_cm": round(100 * vs[0][1], 2),
                    "agree": vs[0][0],
                    # the reference against itself (draw 1 against draw 0)
                    "reproducible": first[0], "dU_self": round(first[2], 3),
                    "mode_self_cm": round(100 * first[1], 2),
                    # rates over all draws: ours against each, and every ordered pair
                    "agree_rate": float(np.mean([v[0] for v in vs])),
                    "self_rate": float(np.mean(pairs))})
            tr.step(d, z)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--every", type=int, default=25)
    ap.add_argument("--ref-draws", type=int, default=5,
                    help="reference steps per snapshot (resampling offsets); >= 2")
    ap.add_argument("--workers", type=int, default=2, help="processes (one per seed)")
    ap.add_argument("--gmm", default="{}", help="JSON: fit_belief_mixture settings")
    args = ap.parse_args()
    gmm = json.loads(args.gmm)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as ex:
        parts = ex.map(_snapshots, args.seeds, [args.every] * len(args.seeds),
                       [max(2, args.ref_draws)] * len(args.seeds), [gmm] * len(args.seeds))
        rows = [r for part in parts for r in part]
    rep = [r for r in rows if r["reproducible"]]
    diffuse = [r for r in rows if not r["reproducible"]]

    def stats(rs, key):
        v = np.array([r[key] for r in rs]) if rs else np.zeros(1)
        return {"median": round(float(np.median(v)), 3),
                "p90": round(float(np.quantile(v, 0.9)), 3), "max": round(float(v.max()), 3)}

    def rates(rs):
        if not rs:
            return {"n": 0}
        return {"n": len(rs),
                "ours_vs_reference": round(float(np.mean([r["agree_rate"] for r in rs])), 3),
                "reference_vs_itself": round(float(np.mean([r["self_rate"] for r in rs])), 3)}

    on_edge = [r for r in rows if r["sensation"] in (0, 1)]  # corner or edge felt
    out = {
        "gmm": gmm, "seeds": args.seeds, "every": args.every, "ref_draws": args.ref_draws,
        "snapshots": len(rows), "wall_s": round(time.perf_counter() - t0, 1),
        "rates_all": rates(rows), "rates_on_an_edge": rates(on_edge),
        "rates_elsewhere": rates([r for r in rows if r["sensation"] not in (0, 1)]),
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


if __name__ == "__main__":
    main()
