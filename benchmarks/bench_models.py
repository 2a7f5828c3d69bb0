"""Benchmarks of blindsearch.models, our code and its peer (the ``gmr`` package) side by side.

Run: ``python benchmarks/bench_models.py [--skip-fit] [--fit-triples 20000] [--k-max 40]``

1. One control step on a K = 101 model (the authors' ``model_full`` when ../shared is
   present, else a random 7-D mixture): direction-consistent GMR, plain GMR, and gmr's
   ``predict`` on one query (which redoes K Cholesky factorisations per call).
2. Batched plain GMR over 100,000 queries: ours vs gmr's ``predict``, results compared.
3. The full fit: synthetic triples (5 segments), K = 1..k_max per segment, 2 workers.
   The machine is shared: the load average before and after is printed, and the CPU
   seconds of the sweep's EM fits alongside the wall time.
4. One EM fit on 7-D data, ours (:class:`blindsearch.models.em.WeightedGaussianMixture`)
   against scikit-learn's ``GaussianMixture`` from the same k-means start, alternated:
   a sweep's fits (one segment of standardised synthetic triples, K = 10 and 40) and a
   final joint fit (all the triples, K = 160 from given parameters); CPU, iterations and
   the largest parameter difference.

BLAS is pinned to one thread in this process (and in the fit's workers).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from blindsearch.models import DirectionConsistentGMR, GaussianMixture, PlainGMR, PolicyModel

REPO = Path(__file__).resolve().parents[1]
MODEL_FULL = REPO.parent / "shared" / "reference-models" / "chambrier2013" / "model_full"


def k101_model() -> tuple[PolicyModel, str]:
    if (MODEL_FULL / "sigma.txt").is_file():
        from blindsearch.models import import_chambrier

        return import_chambrier(MODEL_FULL, u_bounds=(0.0, 1.0)), "authors' model_full (K=101)"
    rng = np.random.default_rng(0)
    k = 101
    a = rng.normal(size=(k, 7, 7)) * 0.1
    g = GaussianMixture(rng.dirichlet(np.ones(k)), rng.normal(scale=0.2, size=(k, 7)),
                        a @ a.transpose(0, 2, 1) + 1e-3 * np.eye(7))
    return PolicyModel(g), "random 7-D mixture (K=101)"


def per_call(fn, n: int, repeats: int = 5) -> tuple[float, float]:
    """Best-of-``repeats`` mean (wall, CPU) seconds per call over ``n`` calls.

    CPU time (``process_time``) leaves out the time this process waited for a core while
    the other engineers' jobs ran: for single-threaded code it is the unloaded cost.
    """
    best_w, best_c, _ = per_call_stats(fn, n, repeats)
    return best_w, best_c


def per_call_stats(fn, n: int, repeats: int) -> tuple[float, float, float]:
    """:func:`per_call` and the median wall per call over the repeats.

    This machine's speed drifts by 2x over seconds (the same ``np.exp`` of 101 values
    measured 0.37 to 1.07 us in 40 s on a quiet machine): many short repeats find its
    unthrottled speed, the best of them is the code's cost and the median says how far
    the drift reached while it ran.
    """
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            fn()
        walls.append((time.perf_counter() - t0) / n)
        cpus.append((time.process_time() - c0) / n)
    return min(walls), min(cpus), float(np.median(walls))


def loadavg() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def bench_single(model: PolicyModel, label: str) -> dict:
    import gmr

    rng = np.random.default_rng(1)
    n_q = 4096
    # A control loop's beliefs move smoothly (a random walk of 2 mm steps over the table,
    # U drifting); the "jumps" case draws every query afresh (many more mode switches).
    walk = np.cumsum(rng.normal(scale=0.002, size=(n_q, 3)), axis=0)
    walk = np.clip(walk + [0.0, 0.0, 0.03], [-0.25, -0.35, 0.025], [0.25, 0.35, 0.2])
    walk_u = np.clip(0.5 + np.cumsum(rng.normal(scale=0.005, size=n_q)), 0, 1)
    jump = np.column_stack([rng.uniform(-0.25, 0.25, n_q), rng.uniform(-0.35, 0.35, n_q),
                            rng.uniform(0.025, 0.2, n_q)])
    jump_u = rng.uniform(0, 1, n_q)
    g = model.gmm
    ref = gmr.GMM(n_components=g.n_components, priors=g.weights, means=g.means,
                  covariances=g.covariances)
    idx = np.array([3, 4, 5, 6])

    rows = []
    medians: list[float] = []  # the direction-consistent rows' median repeat
    calls, repeats = n_q // 4, 24  # short repeats: the best finds the unthrottled speed
    for case, xs, us in (("smooth belief", walk, walk_u), ("jumping belief", jump, jump_u)):
        dc = DirectionConsistentGMR(model, rng=np.random.default_rng(2))
        plain = PlainGMR(model)
        st = {"i": 0, "h": np.array([1.0, 0.0, 0.0])}

        def dc_step(dc=dc, st=st, xs=xs, us=us):
            i = st["i"] = (st["i"] + 1) % n_q
            st["h"] = dc.direction(xs[i], us[i], st["h"])

        def plain_step(plain=plain, st=st, xs=xs, us=us):
            i = st["i"] = (st["i"] + 1) % n_q
            plain.direction(xs[i], us[i])

        w, c, med = per_call_stats(dc_step, calls, repeats)
        medians.append(med)
        rows.append((f"DirectionConsistentGMR.direction, {case}", w, c))
        rows.append((f"  (mode switches in those {repeats} x {calls} steps: {dc.n_switches})",
                     None, None))
        dc.reset()
        rows.append((f"PlainGMR.direction, {case}", *per_call(plain_step, calls, repeats)))
    q = np.column_stack([jump, jump_u])
    st = {"i": 0}

    def gmr_step():
        i = st["i"] = (st["i"] + 1) % n_q
        ref.predict(idx, q[i:i + 1])

    t_gmr = per_call(gmr_step, 20, repeats=3)
    rows.append(("gmr GMM.predict (1 query)", *t_gmr))
    print(f"## 1. One control step, {label}")
    print(f"load average before: {loadavg()}")
    print("| call | wall per query | CPU per query | vs gmr (wall) |")
    print("| --- | ---: | ---: | ---: |")
    t_dc = None
    for name, w, c in rows:
        if w is None:
            print(f"| {name} | | | |")
            continue
        if t_dc is None:
            t_dc = (w, c)
        print(f"| {name} | {w * 1e6:.1f} us | {c * 1e6:.1f} us | {t_gmr[0] / w:.0f}x |")
    print(f"(acceptance: direction-consistent <= 50 us, smooth belief: wall "
          f"{'PASS' if t_dc[0] <= 50e-6 else 'FAIL'}, CPU "
          f"{'PASS' if t_dc[1] <= 50e-6 else 'FAIL'}; load average after {loadavg()})\n")
    return {"dc_wall_us": t_dc[0] * 1e6, "dc_cpu_us": t_dc[1] * 1e6,
            "dc_median_wall_us": medians[0] * 1e6, "repeats": repeats, "calls": calls,
            "gmr_wall_us": t_gmr[0] * 1e6, "model": label}


def bench_batch(model: PolicyModel, label: str, n: int = 100_000) -> dict:
    import gmr

    rng = np.random.default_rng(3)
    X = np.column_stack([rng.uniform(-0.3, 0.3, n), rng.uniform(-0.4, 0.4, n),
                         rng.uniform(0.0, 0.25, n), rng.uniform(0, 1, n)])
    g = model.gmm
    ref = gmr.GMM(n_components=g.n_components, priors=g.weights, means=g.means,
                  covariances=g.covariances)
    idx = [3, 4, 5, 6]
    best_ours, best_gmr = np.inf, np.inf
    for _ in range(3):  # interleaved, so load changes hit both alike
        t0 = time.perf_counter()
        ours = g.regress(idx, X)
        best_ours = min(best_ours, time.perf_counter() - t0)
        t0 = time.perf_counter()
        theirs = ref.predict(np.array(idx), X)
        best_gmr = min(best_gmr, time.perf_counter() - t0)
    diff = float(np.abs(ours - theirs).max())
    scale = float(np.abs(theirs).max())
    ratio = best_gmr / best_ours
    print(f"## 2. Batched plain GMR, {n:,} queries, {label}")
    print(f"load average before: {loadavg()}")
    print("| implementation | time | queries/s |")
    print("| --- | ---: | ---: |")
    print(f"| blindsearch GaussianMixture.regress | {best_ours:.3f} s | {n / best_ours:,.0f} |")
    print(f"| gmr GMM.predict | {best_gmr:.3f} s | {n / best_gmr:,.0f} |")
    print(f"ratio {ratio:.1f}x; max |difference| {diff:.2e} (max |value| {scale:.2e}) "
          f"(acceptance: >= 3x with equal results: "
          f"{'PASS' if ratio >= 3 and diff <= 1e-9 * max(scale, 1) else 'FAIL'})\n")
    return {"ours_s": best_ours, "gmr_s": best_gmr, "ratio": ratio, "queries": n,
            "equal": bool(diff <= 1e-9 * max(scale, 1)), "max_diff": diff}


def bench_fit(n: int, k_max: int, workers: int, patience: int) -> dict:
    from blindsearch.models import fit_policy
    from blindsearch.models.testing import synthetic_triples

    df = synthetic_triples(n, np.random.default_rng(0))
    print(f"## 3. Full fit: {n:,} synthetic triples, 5 segments, K = 1..{k_max} each, "
          f"{workers} workers, patience {patience or 'off (whole range)'}")
    before = loadavg()
    t0, c0 = time.perf_counter(), time.process_time()
    model, report = fit_policy(df, k_min=1, k_max=k_max, workers=workers, seed=0,
                               patience=patience)
    wall = time.perf_counter() - t0
    main_cpu = time.process_time() - c0
    s = report.seconds
    print(f"load average before: {before}; after: {loadavg()}")
    print(f"K per segment {report.k_per_segment}; total K {report.total_k}; "
          f"log-likelihood/triple {report.log_likelihood_init:.4f} (init) -> "
          f"{report.log_likelihood_final:.4f} (final, {report.final_n_iter} EM iterations)")
    print("largest K fitted per segment: "
          f"{ {x.name: x.k_values[-1] for x in report.segments} }")
    print("| stage | wall s |")
    print("| --- | ---: |")
    print(f"| BIC sweep ({sum(len(x.k_values) for x in report.segments)} fits) | "
          f"{s['sweep']:.1f} (EM CPU in workers {s['sweep_cpu']:.1f} s) |")
    print(f"| restarts at the chosen K | {s['restarts']:.1f} |")
    print(f"| final EM (K={report.total_k}, {n:,} triples, 1 process) | {s['final_em']:.1f} |")
    print(f"| total | {wall:.1f} (CPU of this process {main_cpu:.1f} s) |")
    print(f"(acceptance: <= 120 s wall on 2 cores: {'PASS' if wall <= 120 else 'FAIL'} "
          f"at this load)\n")
    return {"wall_s": wall, "triples": n, "k_max": k_max, "workers": workers,
            "total_k": report.total_k, "sweep_s": s["sweep"], "sweep_em_cpu_s": s["sweep_cpu"],
            "restarts_s": s["restarts"], "final_em_s": s["final_em"]}


def bench_em(n: int = 20_000, repeats: int = 3) -> dict:
    """Section 4: our EM against scikit-learn's on the same data and start, alternated;
    CPU of each (best of ``repeats``), the ratio, and the largest parameter difference."""
    import warnings

    from sklearn.mixture import GaussianMixture as SkGMM

    from blindsearch.models.em import WeightedGaussianMixture
    from blindsearch.models.fit import SEGMENTATIONS, training_matrix
    from blindsearch.models.testing import synthetic_triples

    df = synthetic_triples(n, np.random.default_rng(0))
    X, keep, _ = training_matrix(df)
    Z = (X - X.mean(axis=0)) / X.std(axis=0)
    labels = np.asarray(SEGMENTATIONS["air+heading"](df)).astype(str)[keep]
    seg = Z[labels == "table+x"]
    k_final = 160
    with warnings.catch_warnings():  # one iteration: a start, not converged by design
        warnings.simplefilter("ignore")
        start = SkGMM(k_final, covariance_type="full", max_iter=1, random_state=0).fit(Z)
    cases = [(f"one segment ({len(seg):,} triples), K = {k}, k-means start", seg,
              dict(n_components=k, random_state=k), {}) for k in (10, 40)]
    cases.append((f"final joint fit ({len(Z):,} triples), K = {k_final}, given start", Z,
                  dict(n_components=k_final), dict(
                      sk=dict(weights_init=start.weights_, means_init=start.means_,
                              precisions_init=np.linalg.inv(start.covariances_)),
                      ours=dict(weights_init=start.weights_, means_init=start.means_,
                                covariances_init=start.covariances_))))
    print("## 4. One EM fit on 7-D data: ours against scikit-learn's GaussianMixture, "
          f"same start, alternated, best of {repeats}")
    print("| fit | ours CPU s | scikit-learn CPU s | ratio | iterations (ours/sk) | "
          "max parameter difference |")
    print("| --- | ---: | ---: | ---: | --- | ---: |")
    rows = []
    for label, data, common, init in cases:
        best = {"ours": np.inf, "sk": np.inf}
        fitted = {}
        for r in range(repeats):
            for who in (("ours", "sk") if r % 2 == 0 else ("sk", "ours")):
                kw = {**common, **init.get(who, {})}
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    c0 = time.process_time()
                    if who == "ours":
                        g = WeightedGaussianMixture(**kw).fit(data)
                    else:
                        g = SkGMM(covariance_type="full", **kw).fit(data)
                    best[who] = min(best[who], time.process_time() - c0)
                fitted[who] = g
        a, b = fitted["ours"], fitted["sk"]
        diff = max(float(np.abs(getattr(a, f) - getattr(b, f)).max())
                   for f in ("weights_", "means_", "covariances_"))
        ratio = best["sk"] / best["ours"]
        print(f"| {label} | {best['ours']:.3f} | {best['sk']:.3f} | {ratio:.1f}x | "
              f"{a.n_iter_}/{b.n_iter_} | {diff:.1e} |")
        rows.append({"fit": label, "ours_s": best["ours"], "sk_s": best["sk"],
                     "ratio": ratio, "n_iter": [a.n_iter_, b.n_iter_], "max_diff": diff})
    print()
    return {"rows": rows, "min_ratio": min(r["ratio"] for r in rows),
            "max_diff": max(r["max_diff"] for r in rows),
            "same_iterations": all(r["n_iter"][0] == r["n_iter"][1] for r in rows)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--skip-fit", action="store_true")
    ap.add_argument("--only-fit", action="store_true")
    ap.add_argument("--fit-triples", type=int, default=20_000)
    ap.add_argument("--k-max", type=int, default=40)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--patience", type=int, default=10, help="0: sweep the whole K range")
    ap.add_argument("--json", type=Path, default=None, help="write the fit's figures here")
    args = ap.parse_args()
    print(f"cores: {os.cpu_count()}; numpy {np.__version__}; BLAS pinned to 1 thread\n")
    with threadpool_limits(1):
        if not args.only_fit:
            model, label = k101_model()
            bench_single(model, label)
            bench_batch(model, label)
        if not args.only_fit:
            bench_em()
        if not args.skip_fit:
            fit = bench_fit(args.fit_triples, args.k_max, args.workers, args.patience)
            if args.json is not None:
                args.json.write_text(json.dumps(fit))


if __name__ == "__main__":
    main()
