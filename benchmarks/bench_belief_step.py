"""One full belief step at N = 1000: ours vs the same step built from scikit-learn.

A step is predict, update (+ resample / move when due), belief GMM, entropy bounds. The
reference does the same predict and update (our filter code), then resamples the
particles to an unweighted set with systematic resampling (scikit-learn takes no sample
weights), finds the modes with ``sklearn.cluster.MeanShift`` and fits
``sklearn.mixture.GaussianMixture`` (full covariances, default tolerance) from those modes
with the same covariance floor (``reg_covar``), then the same entropy bounds.

MeanShift has a flat kernel; its radius is ``sqrt(7) * bandwidth``, the radius at which
the density it climbs (Epanechnikov-smoothed, per-axis variance r^2 / 7 in 3-D) is
smoothed as much as by our Gaussian kernel of standard deviation ``bandwidth``. Two
reference variants are timed: seeds at every particle (MeanShift's default, the textbook
algorithm: every point climbs to its mode) and ``bin_seeding=True`` (its fast mode).

Beliefs from five phases of a scripted search on the default scene (in the air, on the
table, on an edge, at the corner, localised after it) are snapshotted and each step is timed
from the same snapshot for all (same random stream, so the particles are identical).
Reported per phase: wall (median) and CPU time, the ratios, the number of components, the
distance from each heavy (>= 5 %) reference component's mean to our nearest mode,
|x̂ - x̂_ref| and |U - U_ref|, (a diagnostic) U of our belief GMM fitted to the
reference's resampled particles, and the reference against itself (the same step
resampled with another offset, and with ``GaussianMixture(random_state=1)``, whose
k-means start is random: how reproducible the reference is). BLAS pinned to one
thread.

    python benchmarks/bench_belief_step.py [--reps 20] [--ref-reps 2]
    python benchmarks/bench_belief_step.py --gmm '{"kernel": "gaussian"}'   # the other summary
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import time
import warnings

import numpy as np
from sklearn.cluster import MeanShift
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits

from blindsearch.belief import BeliefTracker, entropy_bounds, fit_belief_gmm
from blindsearch.belief.resampling import systematic
from blindsearch.scene import Scene


def _path():
    p = [np.array([0.05, 0.0, 0.12])]
    for to in ([0.05, 0.0, 0.03], [0.248, 0.0, 0.03], [0.248, 0.348, 0.03],
               [0.10, 0.348, 0.03]):
        to = np.asarray(to, float)
        a = p[-1]
        n = int(np.ceil(np.linalg.norm(to - a) / 0.002))
        p.extend(a + (to - a) * (i / n) for i in range(1, n + 1))
    return np.array(p)


PHASES = {"air": 20, "table": 100, "edge": 250, "corner": 320, "localised": 380}


def reference_step(tr: BeliefTracker, d, z, radius: float, floor: float, bin_seeding: bool,
                   resample_rng: np.random.Generator | None = None, random_state: int = 0):
    pf = tr.filter
    pf.predict(d, tr.motion.noise_std(d, tr.dt))
    pf.update(z)
    x = pf.particles[systematic(pf.weights, pf.rng if resample_rng is None else resample_rng)]
    ms = MeanShift(bandwidth=radius, bin_seeding=bin_seeding).fit(x)
    centers = ms.cluster_centers_
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gm = GaussianMixture(len(centers), covariance_type="full", means_init=centers,
                             reg_covar=floor ** 2, random_state=random_state).fit(x)
    _, hi = entropy_bounds(gm.weights_, gm.means_, gm.covariances_)
    order = np.argsort(-gm.weights_)
    return gm.weights_[order], gm.means_[order], hi, x


def _timed(fn, snap: BeliefTracker, reps: int):
    """Median wall and CPU seconds of ``fn(copy)`` on ``reps`` fresh copies of ``snap``
    (the copying is not timed), and the last result."""
    walls, cpus = [], []
    out = None
    for _ in range(reps):
        a = copy.deepcopy(snap)
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn(a)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return float(np.median(walls)), float(np.median(cpus)), out


def measure(reps: int = 20, ref_reps: int = 2, gmm: str = "{}") -> dict:
    """The five phases: our step, the two references, their agreement, and the floor (one
    likelihood evaluation over the same particles, the least work a step can do)."""
    scene = Scene.default()
    path = _path()
    sens = scene.sensation(path)
    out = {"loadavg_before": os.getloadavg(), "particles": 1000, "gmm": gmm, "phases": []}
    with threadpool_limits(1):
        tr = BeliefTracker(scene, 1000, np.random.default_rng(0),
                           init=scene.start_region("above"), gmm=json.loads(gmm))
        snaps = {}
        for i in range(1, len(path)):
            for name, k in PHASES.items():
                if i == k:
                    snaps[name] = (copy.deepcopy(tr), i)
            tr.step(path[i] - path[i - 1], sens[i])
        bw = tr.bandwidth
        radius = float(np.sqrt(7.0)) * bw
        for name, (snap, i) in snaps.items():
            d, z = path[i] - path[i - 1], sens[i]
            t_ours, c_ours, s = _timed(lambda a, d=d, z=z: a.step(d, z), snap, reps)
            x_now = snap.particles.copy()
            _, c_floor, _ = _timed(lambda a, x=x_now, z=z: a.filter.model.loglik(x, z), snap,
                                   reps)
            row = {"phase": name, "step": i, "ours_ms": round(1e3 * t_ours, 2),
                   "ours_cpu_ms": round(1e3 * c_ours, 2), "modes_ours": int(s.n_modes),
                   "U": round(s.U, 3), "floor_cpu_ms": round(1e3 * c_floor, 3),
                   "vs_floor": round(c_ours / max(c_floor, 1e-9), 1)}
            for label, bins in (("all_seeds", False), ("bin_seeding", True)):
                t_ref, c_ref, (w_ref, mu_ref, u_ref, x_ref) = _timed(
                    lambda a, d=d, z=z, bins=bins: reference_step(
                        a, d, z, radius, tr.covariance_floor, bins), snap, ref_reps)
                heavy = mu_ref[w_ref >= 0.05]
                modes = s.means[:s.n_modes]
                dist = [float(np.min(np.linalg.norm(modes - m, axis=1))) for m in heavy]
                row[label] = {
                    "ms": round(1e3 * t_ref, 1), "cpu_ms": round(1e3 * c_ref, 1),
                    "speedup_wall": round(t_ref / t_ours, 1),
                    "speedup_cpu": round(c_ref / max(c_ours, 1e-9), 1),
                    "modes": len(w_ref), "heavy_modes": len(heavy),
                    "max_heavy_mode_dist_cm": round(100 * max(dist), 2) if dist else None,
                    "x_hat_dist_cm": round(100 * float(np.linalg.norm(s.x_hat - mu_ref[0])),
                                           2),
                    "U_ref": round(u_ref, 3), "dU": round(abs(s.U - u_ref), 3)}
                # Diagnostic: our belief GMM on the reference's resampled (unweighted)
                # particles, which separates "resampled vs weighted" from "which algorithm".
                g = fit_belief_gmm(x_ref, np.ones(len(x_ref)), bw,
                                   covariance_floor=tr.covariance_floor)
                row[label]["U_ours_on_resampled"] = round(entropy_bounds(*g)[1], 3)
                if bins:
                    continue
                # The reference against itself: the same step, resampled with another
                # offset, and with GaussianMixture's other random_state (its k-means
                # start). Where it cannot reproduce its own modes and U, no method can
                # agree with it more closely than this.
                for key, kw in (("self", {"resample_rng": np.random.default_rng(1)}),
                                ("self_random_state", {"random_state": 1})):
                    w2, mu2, u2, _ = reference_step(copy.deepcopy(snap), d, z, radius,
                                                    tr.covariance_floor, False, **kw)
                    dist2 = [float(np.min(np.linalg.norm(mu2 - m, axis=1))) for m in heavy]
                    row[label][key] = {
                        "modes": len(w2), "max_heavy_mode_dist_cm": round(100 * max(dist2), 2),
                        "dU": round(abs(u2 - u_ref), 3)}
            out["phases"].append(row)
    out["half_bandwidth_cm"] = 100 * bw / 2
    out["loadavg_after"] = os.getloadavg()
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=20, help="repetitions of our step")
    ap.add_argument("--ref-reps", type=int, default=2, help="repetitions of each reference")
    ap.add_argument("--gmm", default="{}",
                    help='JSON: belief-GMM settings for ours, e.g. \'{"kernel": "gaussian"}\'')
    args = ap.parse_args()
    print(json.dumps(measure(args.reps, args.ref_reps, args.gmm), indent=1))


if __name__ == "__main__":
    main()
