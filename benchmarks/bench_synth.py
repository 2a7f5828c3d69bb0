"""Acceptance measurements of ``blindsearch synth`` (issue 4), written to a JSON file.

Run: ``python benchmarks/bench_synth.py [--work DIR] [--seed 0] [--skip-fit]``

1. **Timing and determinism**: ``blindsearch synth --out D`` with no other option (the
   default protocol, all cores), timed (wall and the CPU seconds of this process and its
   workers), run twice with the same seed; the two datasets' frames and episode tables
   must be identical. There is no peer implementation of a blind demonstrator to run
   beside it; the machine is shared, so the load average before and after is printed.
2. **Summary**: success rate, episodes per start region, strategy counts, the median
   fraction of on-table time within 3 cm of the rim per risk attitude.
3. **Reconstruction recovers the belief**: ``blindsearch belief D --out T.parquet``
   (defaults), then the median over all steps of |x̂ - demonstrator's own belief| against
   that of a dead-reckoning estimate started from the start region's centre (the region
   centre plus the tracked displacement since the first frame: perfect odometry, no
   touch).
4. **Learnability**: every 5th episode held out (30 of 150), a policy GMM fitted
   (``blindsearch.models.fit_policy``, defaults) on the others' triples, and on the
   held-out moving triples the angle between the plain-GMR direction at (x̂, U) and the
   demonstrated direction, median per phase: air (air felt), surface, edge (edge or
   corner felt), after a corner (on the table within 3 s after a corner was felt), and
   the whole table.

BLAS is pinned to one thread (here and in the workers).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402


def cpu_seconds() -> float:
    """CPU seconds of this process and its finished children."""
    a = resource.getrusage(resource.RUSAGE_SELF)
    b = resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def run_cli(args: list[str]) -> tuple[float, float]:
    """Run ``blindsearch ARGS`` in a subprocess; (wall, CPU) seconds."""
    c0 = cpu_seconds()
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "blindsearch", *args], check=True,
                   stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0, cpu_seconds() - c0


def same_dataset(a: Path, b: Path) -> bool:
    from blindsearch.ingest import read_dataset

    da, db = read_dataset(a), read_dataset(b)
    if len(da) != len(db):
        return False
    cols = [c for c in da.episodes.columns if c not in ("source_file", "data_file")]
    if not da.episodes[cols].equals(db.episodes[cols]):
        return False
    return all(da.episode(i).equals(db.episode(i)) for i in range(len(da)))


def phase_labels(tr: pd.DataFrame, after_corner_s: float = 3.0) -> pd.Series:
    """air / surface / edge / after_corner per triple (from the real sensation)."""
    s = tr[["s_corner", "s_edge", "s_surface", "s_air"]].to_numpy()
    k = np.argmax(s, axis=1)
    lab = np.array(["edge", "edge", "surface", "air"], dtype=object)[k]
    last_corner = pd.Series(np.where(k == 0, tr["t"].to_numpy(), np.nan), index=tr.index)
    last_corner = last_corner.groupby(tr["episode_index"]).ffill()
    since = tr["t"].to_numpy() - last_corner.to_numpy()
    after = (k != 3) & (k != 0) & (since <= after_corner_s)
    lab[after] = "after_corner"
    return pd.Series(lab, index=tr.index)


def reconstruction_errors(ds_path: Path, tr: pd.DataFrame) -> dict[str, float]:
    from blindsearch.ingest import read_dataset

    ds = read_dataset(ds_path)
    rec, dr, rec_true = [], [], []
    for i in range(len(ds)):
        f = ds.episode(i)
        meta = ds.episodes.iloc[i]
        centre = ds.scene.start_region(str(meta["start_region"])).box.center
        p = f[["x", "y", "z"]].to_numpy()
        b = f[["belief_x", "belief_y", "belief_z"]].to_numpy()
        t = tr[tr["episode_index"] == i].set_index("frame_index")
        fi = f["frame_index"].to_numpy()
        xh = t.loc[fi, ["bx", "by", "bz"]].to_numpy()
        rec.append(np.linalg.norm(xh - b, axis=1))
        dr.append(np.linalg.norm(centre + (p - p[0]) - b, axis=1))
        rec_true.append(np.linalg.norm(xh - p, axis=1))
    rec_a, dr_a, rt = (np.concatenate(v) for v in (rec, dr, rec_true))
    return {"steps": int(len(rec_a)),
            "median_reconstruction_to_belief_m": float(np.median(rec_a)),
            "median_dead_reckoning_to_belief_m": float(np.median(dr_a)),
            "median_reconstruction_to_true_m": float(np.median(rt)),
            "fraction_steps_reconstruction_closer": float(np.mean(rec_a < dr_a))}


def learnability(tr: pd.DataFrame, seed: int, workers: int, hold_every: int = 5
                 ) -> dict[str, object]:
    from blindsearch.models import PlainGMR, fit_policy

    ep = tr["episode_index"].to_numpy()
    test = ep % hold_every == hold_every - 1
    t0 = time.perf_counter()
    model, _ = fit_policy(tr[~test], seed=seed, workers=workers)
    fit_s = time.perf_counter() - t0
    te = tr[test & tr["moving"].to_numpy()]
    gmr = PlainGMR(model)
    b = te[["bx", "by", "bz"]].to_numpy()
    u = te[model.u_feature].to_numpy() if hasattr(model, "u_feature") else te["U"].to_numpy()
    d = te[["dx", "dy", "dz"]].to_numpy()
    pred = np.array([gmr.direction(b[i], float(u[i])) for i in range(len(te))])
    cos = np.clip(np.sum(pred * d, axis=1), -1.0, 1.0)
    ang = np.degrees(np.arccos(cos))
    phase = phase_labels(te).to_numpy()
    out: dict[str, object] = {"components": int(model.n_components), "fit_s": fit_s,
                              "train_episodes": int(len(np.unique(ep[~test]))),
                              "test_episodes": int(len(np.unique(ep[test]))),
                              "test_triples": int(len(te))}
    # Reference: the greedy direction, straight from x̂ to the goal (what a policy that
    # learned nothing about the demonstrators' strategies would do).
    from blindsearch.scene import Scene

    g = Scene.default().goal_center - b
    g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)
    ang_g = np.degrees(np.arccos(np.clip(np.sum(g * d, axis=1), -1.0, 1.0)))
    per = {}
    masks = {name: phase == name for name in ("air", "surface", "edge", "after_corner")}
    masks["table"] = phase != "air"
    for name, m in masks.items():
        per[name] = {"n": int(m.sum()),
                     "median_deg": float(np.median(ang[m])) if m.any() else float("nan"),
                     "greedy_median_deg": float(np.median(ang_g[m])) if m.any()
                     else float("nan")}
    out["per_phase"] = per
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", default="/tmp/bench_synth", help="scratch directory")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--reuse", action="store_true", help="reuse D and T.parquet if present")
    ap.add_argument("--skip-fit", action="store_true")
    ap.add_argument("--out", default=None, help="JSON results (default WORK/results.json)")
    a = ap.parse_args()
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    res: dict[str, object] = {"load_before": os.getloadavg()}
    d1, d2, tp = work / "D", work / "D_again", work / "T.parquet"
    if not (a.reuse and d1.is_dir()):
        w, c = run_cli(["synth", "--out", str(d1), "--seed", str(a.seed), "--quiet"])
        w2, c2 = run_cli(["synth", "--out", str(d2), "--seed", str(a.seed), "--quiet"])
        res["synth_wall_s"] = [w, w2]
        res["synth_cpu_s"] = [c, c2]
        res["deterministic"] = same_dataset(d1, d2)
        print(f"synth: wall {w:.1f} s / {w2:.1f} s, CPU {c:.1f} s / {c2:.1f} s, "
              f"identical: {res['deterministic']}", flush=True)
    s = json.loads((d1 / "synth_summary.json").read_text())
    res["summary"] = s
    print(f"success {s['success_rate']:.3f}, frames {s['frames']}, regions "
          f"{s['episodes_by_region']}, edge time {s['edge_time_fraction_by_risk']}", flush=True)
    if not (a.reuse and tp.is_file()):
        w, c = run_cli(["belief", str(d1), "--out", str(tp), "--seed", str(a.seed)])
        res["belief_wall_s"], res["belief_cpu_s"] = w, c
        print(f"belief: wall {w:.1f} s", flush=True)
    tr = pd.read_parquet(tp)
    res["reconstruction"] = reconstruction_errors(d1, tr)
    print(json.dumps(res["reconstruction"]), flush=True)
    if not a.skip_fit:
        res["learnability"] = learnability(tr, a.seed, a.workers)
        print(json.dumps(res["learnability"]), flush=True)
    res["load_after"] = os.getloadavg()
    out = Path(a.out) if a.out else work / "results.json"
    out.write_text(json.dumps(res, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
