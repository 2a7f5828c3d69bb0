"""Benchmark: the closed search loop against real time, with the split of the work.

One core (BLAS pinned to one thread), N = 1000 particles, the simulated WAM at 100 Hz
over a 1 kHz simulation. For each belief rate (every 1, 2, 4 control periods) and
controller, a few runs from each start region; reported:

* the real-time factor = simulated seconds / wall seconds (the peer is the clock: >= 2x
  is the issue's bar), and the same on CPU seconds of this process (``time.process_time``:
  on the shared, loaded machine the wall clock also counts the time other people's jobs
  hold the core; the CPU time is what one dedicated core would take, so the verdict is
  read on it, and the load average is printed beside it);
* per control period, the CPU time of physics (``arm.command``: impedance controller +
  MuJoCo), controller (``advance`` + ``velocity``: reflex proposals, policy query, speed
  law; the reflexes' detectors, ``observe``, count with the loop's own bookkeeping), filter
  (``ParticleFilter.predict`` + ``update``, with resampling and moves) and belief GMM
  (mean-shift + EM + entropy: the rest of ``BeliefTracker.step``), each measured by
  wrapping that call here; the rest is the loop's own bookkeeping.

The tracker is built as ``run_episode`` builds it (robot motion model, recovery particles
at 0.1 per second) and handed in so its filter can be timed.

Usage::

    python benchmarks/bench_loop.py [--model DIR] [--seconds 20] [--runs-per-region 1]
        [--belief-every 1,2,4] [--controllers gmr,greedy] [--profile OUT.prof]
        [--gmm JSON] [--json]

``--json`` prints the totals of each controller, rate and hold as one JSON object, with a
digest of every run's trajectory (its numeric columns): two commits whose loop gives the
same results give the same digests (``python -m benchmarks --only loop --baseline REV``).

``--profile`` runs one gmr episode (front region, the first ``--belief-every`` rate) under
cProfile instead and prints the 25 most expensive functions (cumulative and own time).

``--model`` is a policy model (``blindsearch fit`` output) or an authors' folder; default
the authors' ``model_full`` from ``../shared`` when present (for the gmr controller's
cost the model's source does not matter, its size K does).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from blindsearch.control import make_arm, make_controller, run_episode
from blindsearch.control.loop import ROBOT_SUMMARY_HOLD, make_tracker
from blindsearch.control.rollout import load_policy
from blindsearch.scene import Scene

HERE = Path(__file__).resolve().parent
SHARED_MODEL = HERE.parent.parent / "shared" / "reference-models" / "chambrier2013" / "model_full"


class Stopwatch:
    """CPU seconds (``time.process_time``) spent inside the wrapped calls."""

    def __init__(self) -> None:
        self.t = 0.0

    def wrap(self, fn):
        def timed(*a, **k):
            t0 = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                self.t += time.process_time() - t0
        return timed


CONTROL_RATE = 100.0
UNIFORM_RATE = 0.1  # run_episode's default recovery particles per second


def one_run(controller, scene, region, seed, n, belief_every, seconds, arm, gmm=None,
            hold=ROBOT_SUMMARY_HOLD):
    rng = np.random.default_rng(seed)
    r_tr = np.random.default_rng(seed + 1000)
    tracker = make_tracker(scene, n, r_tr, scene.start_region(region), belief_every,
                           CONTROL_RATE, UNIFORM_RATE, gmm=gmm, summary_hold=hold)
    filt, belief, ctrl, phys = Stopwatch(), Stopwatch(), Stopwatch(), Stopwatch()
    # the filter's own steps inside the tracker; the rest of step() is the GMM
    tracker.filter.predict = filt.wrap(tracker.filter.predict)
    tracker.filter.update = filt.wrap(tracker.filter.update)
    tracker.step = belief.wrap(tracker.step)
    controller.velocity = ctrl.wrap(controller.velocity)
    controller.advance = ctrl.wrap(controller.advance)
    arm_obj = make_arm(arm, scene, CONTROL_RATE)  # the WAM draws no random numbers
    arm_obj.command = phys.wrap(arm_obj.command)
    t0, c0 = time.perf_counter(), time.process_time()
    res = run_episode(controller, scene, region, rng, arm=arm_obj, n_particles=n,
                      time_budget=seconds, belief_every=belief_every, tracker=tracker,
                      control_rate=CONTROL_RATE)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    traj = res.trajectory.select_dtypes("number").to_numpy(dtype=float)
    return {"sim": res.duration, "wall": wall, "cpu": cpu, "steps": res.summary["steps"],
            "physics": phys.t, "controller": ctrl.t, "filter": filt.t,
            "gmm": belief.t - filt.t, "reached": res.reached, "held": tracker.n_held,
            "digest": hashlib.sha256(np.ascontiguousarray(traj).tobytes()).hexdigest()[:16]}


def profile(model, scene, args) -> None:
    import cProfile
    import pstats

    c = make_controller("gmr" if model is not None else "greedy", model=model, scene=scene)
    with cProfile.Profile() as pr:
        r = one_run(c, scene, scene.start_regions[0].name, 0, args.particles,
                    int(args.belief_every.split(",")[0]), args.seconds, args.arm, args.gmm,
                    int(args.summary_hold.split(",")[0]))
    pr.dump_stats(args.profile)
    print(f"# profile of one run: {r['sim']:.1f} s simulated, {r['cpu']:.1f} CPU s "
          f"({r['steps']} periods)")
    st = pstats.Stats(pr)
    st.sort_stats("cumulative").print_stats(25)
    st.sort_stats("tottime").print_stats(25)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=None)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--runs-per-region", type=int, default=1)
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--arm", default="wam")
    ap.add_argument("--belief-every", default="1,2,4")
    ap.add_argument("--controllers", default="gmr,greedy")
    ap.add_argument("--summary-hold", default=f"0,{ROBOT_SUMMARY_HOLD}",
                    help="belief steps that may hold the summary (comma list, interleaved "
                         "run by run; default 0 and the loop's default)")
    ap.add_argument("--profile", default=None, metavar="OUT.prof")
    ap.add_argument("--json", action="store_true",
                    help="print one JSON object (the totals and each run's trajectory digest "
                         "a controller, rate and hold) instead of the table")
    ap.add_argument("--gmm", type=json.loads, default=None, metavar="JSON",
                    help="belief-GMM settings (fit_belief_mixture keywords), e.g. "
                         "'{\"kernel\": \"gaussian\"}'")
    args = ap.parse_args()
    scene = Scene.default()
    model_path = args.model or (str(SHARED_MODEL) if SHARED_MODEL.is_dir() else None)
    model = load_policy(model_path) if model_path else None
    if args.profile:
        with threadpool_limits(1):
            profile(model, scene, args)
        return
    say = (lambda *a, **k: None) if args.json else print
    out: list[dict] = []
    say(f"# closed loop, {args.particles} particles, arm {args.arm}, one core "
          f"(os.cpu_count()={os.cpu_count()}), model {model_path} "
          f"(K={getattr(model, 'n_components', '-')}), {args.seconds:g} s budget per run, "
          f"belief GMM {args.gmm or 'default'}")
    say(f"# load average at start: {_load()}")
    say("| controller | belief rate | summary hold | runs | reached | held | sim s | wall s "
          "| CPU s | real-time x (wall) | real-time x (CPU) | physics ms | controller ms | "
          "filter ms | belief GMM ms | other ms | per period ms (CPU) | load avg |")
    say("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    with threadpool_limits(1):
        # One short untimed episode first: the first WAM reset imports scipy.optimize for
        # its IK (about 1.5 s), which is start-up, not loop cost.
        one_run(make_controller("greedy", scene=scene), scene, scene.start_regions[0].name,
                0, args.particles, 2, 0.05, args.arm)
        for cname in args.controllers.split(","):
            if cname in ("gmr", "gmr-plain", "hybrid") and model is None:
                continue
            holds = [int(v) for v in args.summary_hold.split(",")]
            for be in (int(v) for v in args.belief_every.split(",")):
                rows: dict[int, list] = {h: [] for h in holds}
                for i, region in enumerate(r.name for r in scene.start_regions):
                    for j in range(args.runs_per_region):
                        for h in holds:  # interleaved: the same load on each
                            c = make_controller(cname, model=model, scene=scene)
                            rows[h].append(one_run(c, scene, region, 100 * i + j,
                                                   args.particles, be, args.seconds,
                                                   args.arm, args.gmm, h))
                for h in holds:
                    if args.json:
                        tot = {k: sum(r[k] for r in rows[h]) for k in
                               ("sim", "cpu", "steps", "reached")}
                        out.append({"controller": cname, "belief_every": be, "hold": h,
                                    **tot, "ms_per_period": 1e3 * tot["cpu"] / tot["steps"],
                                    "digests": [r["digest"] for r in rows[h]]})
                    else:
                        _print_row(cname, be, h, rows[h])
    if args.json:
        print(json.dumps({"rows": out}))


def _print_row(cname: str, be: int, hold: int, rows: list) -> None:
    tot = {k: sum(r[k] for r in rows) for k in rows[0] if k != "digest"}
    per = 1000.0 / tot["steps"]
    rtf = tot["sim"] / tot["cpu"]
    other = tot["cpu"] - tot["physics"] - tot["controller"] - tot["filter"] - tot["gmm"]
    print(f"| {cname} | {CONTROL_RATE / be:.0f} Hz | {hold} | {len(rows)} | {tot['reached']} "
          f"| {tot['held'] / max(tot['steps'] / be, 1):.2f} | "
          f"{tot['sim']:.1f} | {tot['wall']:.1f} | {tot['cpu']:.1f} | "
          f"{tot['sim'] / tot['wall']:.2f}x | {rtf:.2f}x | "
          f"{tot['physics'] * per:.2f} | {tot['controller'] * per:.3f} | "
          f"{tot['filter'] * per:.2f} | {tot['gmm'] * per:.2f} | {other * per:.2f} | "
          f"{tot['cpu'] * per:.2f} | {_load()} |", flush=True)


def _load() -> str:
    try:
        return " ".join(f"{v:.1f}" for v in os.getloadavg())
    except OSError:
        return "-"


if __name__ == "__main__":
    main()
