"""Benchmark: the closed search loop against real time, with the split of the work.

One core (BLAS pinned to one thread), N = 1000 particles, the simulated WAM at 100 Hz
over a 1 kHz simulation. For each belief rate (every 1, 2, 4 control periods) and
controller, a few runs from each start region; reported:

* the real-time factor = simulated seconds / wall seconds (the peer is the clock: >= 2x
  is the issue's bar);
* per control period, the wall time of physics (``arm.command``: impedance controller +
  MuJoCo), controller (policy query + speed law), filter (``ParticleFilter.predict`` +
  ``update``, with resampling and moves) and belief GMM (mean-shift + EM + entropy: the
  rest of ``BeliefTracker.step``).

Usage::

    python benchmarks/bench_loop.py [--model DIR] [--seconds 20] [--runs-per-region 1]

``--model`` is a policy model (``blindsearch fit`` output) or an authors' folder; default
the authors' ``model_full`` from ``../shared`` when present (for the gmr controller's
cost the model's source does not matter, its size K does).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from blindsearch.belief import ROBOT_MOTION, BeliefTracker
from blindsearch.control import make_controller, run_episode
from blindsearch.control.rollout import load_policy
from blindsearch.scene import Scene

HERE = Path(__file__).resolve().parent
SHARED_MODEL = HERE.parent.parent / "shared" / "reference-models" / "chambrier2013" / "model_full"


class Stopwatch:
    def __init__(self) -> None:
        self.t = 0.0

    def wrap(self, fn):
        def timed(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                self.t += time.perf_counter() - t0
        return timed


def one_run(controller, scene, region, seed, n, belief_every, seconds, arm):
    rng = np.random.default_rng(seed)
    r_tr = np.random.default_rng(seed + 1000)
    tracker = BeliefTracker(scene, n_particles=n, rng=r_tr, init=scene.start_region(region),
                            motion=ROBOT_MOTION, dt=belief_every / 100.0)
    filt = Stopwatch()
    # time the filter's own steps inside the tracker; the rest of step() is the GMM
    tracker.filter.predict = filt.wrap(tracker.filter.predict)
    tracker.filter.update = filt.wrap(tracker.filter.update)
    t0 = time.perf_counter()
    res = run_episode(controller, scene, region, rng, arm=arm, n_particles=n,
                      time_budget=seconds, belief_every=belief_every, tracker=tracker)
    wall = time.perf_counter() - t0
    tm = res.summary["timing"]
    return {"sim": res.duration, "wall": wall, "steps": res.summary["steps"],
            "physics": tm["physics"], "controller": tm["controller"], "filter": filt.t,
            "gmm": tm["belief"] - filt.t, "reached": res.reached}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=None)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--runs-per-region", type=int, default=1)
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--arm", default="wam")
    ap.add_argument("--belief-every", default="1,2,4")
    ap.add_argument("--controllers", default="gmr,greedy")
    args = ap.parse_args()
    scene = Scene.default()
    model_path = args.model or (str(SHARED_MODEL) if SHARED_MODEL.is_dir() else None)
    model = load_policy(model_path) if model_path else None
    print(f"# closed loop, {args.particles} particles, arm {args.arm}, one core "
          f"(os.cpu_count()={os.cpu_count()}), model {model_path} "
          f"(K={getattr(model, 'n_components', '-')})")
    print("| controller | belief rate | runs | sim s | wall s | real-time factor | "
          "physics ms | controller ms | filter ms | belief GMM ms | per period ms |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    with threadpool_limits(1):
        for cname in args.controllers.split(","):
            if cname in ("gmr", "gmr-plain", "hybrid") and model is None:
                continue
            for be in (int(v) for v in args.belief_every.split(",")):
                rows = []
                for i, region in enumerate(r.name for r in scene.start_regions):
                    for j in range(args.runs_per_region):
                        c = make_controller(cname, model=model, scene=scene)
                        rows.append(one_run(c, scene, region, 100 * i + j, args.particles,
                                            be, args.seconds, args.arm))
                tot = {k: sum(r[k] for r in rows) for k in rows[0] if k != "reached"}
                per = 1000.0 / tot["steps"]
                print(f"| {cname} | {100 / be:.0f} Hz | {len(rows)} | {tot['sim']:.1f} | "
                      f"{tot['wall']:.1f} | {tot['sim'] / tot['wall']:.2f}x | "
                      f"{tot['physics'] * per:.2f} | {tot['controller'] * per:.3f} | "
                      f"{tot['filter'] * per:.2f} | {tot['gmm'] * per:.2f} | "
                      f"{tot['wall'] * per:.2f} |", flush=True)


if __name__ == "__main__":
    main()
