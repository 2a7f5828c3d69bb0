"""Every benchmark of blindsearch in one command, and the one table of current results.

``python -m benchmarks`` runs every group below (hours: the robustness studies are
hundreds of WAM runs), ``--only loop,belief_step`` the named groups, ``--quick`` every
group at a reduced size (minutes; its figures are kept apart from the full ones and a bar
stated for a size, e.g. "150 demonstrations", is not judged at another). Each group runs
our code and its peer on the same inputs in the same process (interleaved where the
scripts interleave), BLAS pinned to one thread, and returns one measurement per *bar*: a
threshold an issue names. The results go to ``benchmarks/results.json`` (the latest full
and quick measurement of every bar, each with its date, commit and machine) and
``benchmarks/RESULTS.md`` is regenerated from it: one table, one row per bar, met or not.
Rows of groups not rerun keep their own date and commit; history lives in git.

The groups call the benchmark scripts beside this file (each also runs alone, with more
detail); their full output goes to ``--log-dir`` (a temporary directory by default).

``--baseline REV`` also measures the stages a user waits for (the reconstruction, the fit)
and the closed loop (whose trajectories it also compares, digest by digest) with the code of
commit ``REV``, alternated with this commit's in the same run: the same
benchmark script, run from a temporary ``git worktree`` of ``REV`` (its ``blindsearch``
first on ``PYTHONPATH``). On a machine whose speed drifts (this one: 2x over seconds, 10-20
% between runs) that ratio is the measure of a change; the absolute figures are not.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
MODEL = REPO / "data" / "policy_model"


@dataclass(frozen=True)
class Bar:
    """A threshold an issue names. ``op`` is ``">="`` or ``"<="`` against ``limit`` in
    ``unit``; None for a measurement the issues ask for without a threshold (reported)."""

    id: str
    issues: str
    what: str
    op: str | None = None
    limit: float | None = None
    unit: str = ""

    @property
    def target(self) -> str:
        if self.op is None:
            return "reported"
        return f"{self.op} {_num(self.limit)}{self.unit}"

    def met(self, value: float) -> bool | None:
        if self.op is None or value is None or not math.isfinite(value):
            return None
        return value >= self.limit if self.op == ">=" else value <= self.limit


@dataclass
class Measured:
    """One bar's measurement. ``value`` is in the bar's unit; ``shown`` is how the table
    prints it; ``setting`` says what ran (sizes, peer); ``judged`` is False where the run's
    size is not the size the bar is stated for (quick mode)."""

    value: float | None
    shown: str
    setting: str
    note: str = ""
    judged: bool = True


def _num(v: float | None) -> str:
    if v is None:
        return "-"
    return f"{v:g}"


# ---------------------------------------------------------------------------- the bars
BARS: dict[str, Bar] = {b.id: b for b in [
    Bar("resampling_10x_filterpy", "3", "systematic resampling against filterpy's (the "
        "lower of N = 1000, 5000), same ancestors", ">=", 10, "x"),
    Bar("belief_step_100x_sklearn", "3, 16", "one belief step (N = 1000) against the same "
        "step from scikit-learn MeanShift + GaussianMixture, CPU, the lowest of five phases",
        ">=", 100, "x"),
    Bar("belief_step_vs_floor", "20", "one belief step against its numpy floor (one touch "
        "likelihood over all particles), CPU, the highest of five phases", "<=", 2, "x"),
    Bar("belief_agrees_as_reference_itself", "3", "belief GMM against the scikit-learn step "
        "over whole scripted searches (heavy modes within half a bandwidth, U within 0.05 "
        "nats): how often ours agrees with a reference draw, over how often two reference "
        "draws agree", ">=", 1, "x"),
    Bar("belief_agreement_reproducible", "3", "the same, on the snapshots where the "
        "reference reproduces itself: share where ours agrees"),
    Bar("belief_step_scaling", "20", "belief step CPU against N = 100 to 10,000 particles: "
        "growth exponent (1 = linear)"),
    Bar("reconstruct_vs_baseline", "20", "belief reconstruction, 40 scripted demonstrations "
        "on 2 workers: CPU a step of --baseline REV's code over this commit's, alternated"),
    Bar("loop_vs_baseline", "20", "closed loop, WAM, gmr and greedy, belief at 50 Hz, one "
        "core: CPU a control period of --baseline REV's code over this commit's, alternated"),
    Bar("fit_vs_baseline", "20", "policy fit, 20,000 triples, K up to 40 a segment, 2 "
        "workers: wall of --baseline REV's code over this commit's, alternated"),
    Bar("reconstruct_150_demos_60s", "3, 16", "belief reconstruction of 150 scripted "
        "demonstrations (~20,000 steps), 2 workers, wall", "<=", 60, " s"),
    Bar("reconstruct_150_demos_30s", "20", "the same reconstruction, the tighter bar", "<=",
        30, " s"),
    Bar("reconstruct_scaling", "20", "reconstruction wall against demonstrations: growth "
        "exponent"),
    Bar("dcgmr_query_50us", "5", "one direction-consistent GMR query, K = 101, wall", "<=",
        50, " us"),
    Bar("batched_gmr_3x_gmr", "5", "batched plain GMR, 100,000 queries, against the gmr "
        "package, equal results", ">=", 3, "x"),
    Bar("fit_20k_triples_120s", "5", "policy fit: 20,000 triples, 5 segments, K = 1..40 "
        "each (BIC, patience 10), 2 workers, wall", "<=", 120, " s"),
    Bar("fit_default_30s", "20", "the same fit, the tighter bar", "<=", 30, " s"),
    Bar("em_vs_sklearn", "20", "one EM fit on 7-D triples (K = 10 and 40 on a segment, K = "
        "160 on all): CPU of scikit-learn's GaussianMixture over ours, same start, the "
        "least of the three"),
    Bar("fit_scaling", "20", "fit wall against triples (2,000 to 100,000): growth exponent"),
    Bar("wam_vs_physics_floor", "20", "WAM control step (mj_step1 + impedance law + mj_step2) "
        "against raw mj_step, per step"),
    Bar("loop_2x_realtime", "6, 16", "closed loop, WAM, 1000 particles, belief at 50 Hz, one "
        "core: simulated / CPU seconds, the lower of gmr and greedy", ">=", 2, "x"),
    Bar("loop_5x_realtime", "20", "the same loop, the tighter bar", ">=", 5, "x"),
    Bar("loop_physics_vs_floor", "20", "the loop's physics per control period against raw "
        "mj_step for the same simulated time"),
    Bar("loop_no_slower_than_before", "18", "closed loop against the code before the "
        "reflex layer (85e91b6), ms a period, gmr", "<=", 1.05, "x"),
    Bar("rollout_workers_scaling", "20", "WAM rollouts on 2 worker processes against 1: "
        "speed-up"),
    Bar("rrd_2000_steps_few_seconds", "7", "Rerun recording of a 2,000-step rollout with "
        "1,000 particles a step, wall (best of the repeats)", "<=", 3, " s"),
    Bar("synth_default_under_a_minute", "4", "blindsearch synth with its defaults (150 "
        "episodes, all cores), wall; two runs identical", "<=", 60, " s"),
    Bar("synth_success_95pct", "4", "synthetic demonstrations that reach the goal", ">=", 95,
        " %"),
    Bar("synth_risk_averse_edge_time", "4", "median share of on-table time within 3 cm of "
        "the rim: risk-averse minus risk-prone", ">=", 0, " pts"),
    Bar("reconstruction_beats_dead_reckoning", "4", "median error of the reconstructed "
        "belief against the demonstrator's own, minus dead reckoning's", "<=", 0, " cm"),
    Bar("learnability_table_30deg", "4", "held-out median angle between plain GMR's "
        "direction and the demonstrated one, on the table", "<=", 30, " deg"),
    Bar("gmr_wam_90pct_each_region", "6", "gmr on the WAM from a uniform belief: goal "
        "reached, the lowest start region", ">=", 90, " %"),
    Bar("localisation_99pct_200_seeds", "16", "scripted searches into a corner, 200 a "
        "prior (workspace and each start region): x̂ within 2 cm, the lowest prior", ">=",
        99, " %"),
    Bar("teleport_recovery_98pct", "16", "false beliefs: the paper's four places x 50 + 20 "
        "random places, WAM, gmr, data/policy_model, 120 s budget: goal found", ">=", 98,
        " %"),
    Bar("evaluate_500_runs_1p2x_hand_split", "17", "blindsearch evaluate, 500 WAM runs on 2 "
        "workers, against the same runs split by hand over 2 processes", "<=", 1.2, "x"),
    Bar("demo_10min", "17", "blindsearch demo, wall (installed; the install not counted)",
        "<=", 600, " s"),
    Bar("demo_3min", "20", "the same demo, the tighter bar", "<=", 180, " s"),
    Bar("fuzz_readers_zero_other", "19", "fuzzed inputs to every reader that neither load "
        "nor fail with the one-line exit-2 error", "<=", 0, ""),
    Bar("fault_injection_zero_other", "19", "SIGKILLed long commands that leave a partial "
        "output or a rerun unlike an uninterrupted one", "<=", 0, ""),
]}


# ---------------------------------------------------------------------------- helpers
def growth_exponent(sizes: list[float], costs: list[float]) -> float:
    """Least-squares slope of log cost against log size."""
    import numpy as np

    x, y = np.log(np.asarray(sizes, float)), np.log(np.asarray(costs, float))
    return float(np.polyfit(x, y, 1)[0])


def _env() -> dict[str, str]:
    return {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
            "MKL_NUM_THREADS": "1", "MPLBACKEND": "Agg", "RERUN_ANALYTICS": "0"}


BASELINE: tuple[Path, str] | None = None
"""(worktree, commit) of ``--baseline REV`` while the suite runs with one, else None."""


@contextlib.contextmanager
def baseline_tree(rev: str) -> Iterator[tuple[Path, str]]:
    """A temporary detached ``git worktree`` of ``rev`` (removed afterwards), and its short
    commit; BadInput-style ``ValueError`` when ``rev`` names no commit."""
    p = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--verify", "--quiet",
                        f"{rev}^{{commit}}"], capture_output=True, text=True)
    if p.returncode != 0:
        raise ValueError(f"--baseline: no commit '{rev}' in {REPO}")
    sha = p.stdout.strip()
    tree = Path(tempfile.mkdtemp(prefix="benchmarks-baseline-")) / "tree"
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "--quiet",
                    str(tree), sha], check=True, capture_output=True)
    try:
        yield tree, sha[:7]
    finally:
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)],
                       capture_output=True)


def _script(log: Path, name: str, *args: str, json_file: Path | None = None,
            tree: Path | None = None) -> Any:
    """Run ``benchmarks/NAME.py ARGS`` (one BLAS thread), its output appended to ``log``;
    returns the JSON it wrote to ``json_file``, else the JSON it printed (the output from
    its first ``{``). With ``tree`` (a worktree of another commit) the same script runs on
    that commit's ``blindsearch``."""
    cmd = [sys.executable, str(HERE / f"{name}.py"), *args]
    env, cwd = _env(), REPO
    if tree is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(tree), *filter(None, [
            os.environ.get("PYTHONPATH")])])
        cwd = tree
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd)
    with log.open("a") as f:
        where = f"(cd {cwd} && PYTHONPATH={env['PYTHONPATH']}) " if tree is not None else ""
        f.write(f"$ {where}{' '.join(cmd)}\n{p.stdout}\n{p.stderr}\n")
    if p.returncode != 0:
        raise RuntimeError(f"{name}.py exited {p.returncode}: {p.stderr.strip()[-300:]}")
    if json_file is not None:
        return json.loads(json_file.read_text())
    return json.loads(p.stdout[p.stdout.index("{"):])


def _cli(log: Path, *args: str) -> float:
    """Run ``blindsearch ARGS``; returns its wall seconds."""
    cmd = [sys.executable, "-m", "blindsearch", *args]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=_env(), cwd=REPO)
    wall = time.perf_counter() - t0
    with log.open("a") as f:
        f.write(f"$ {' '.join(cmd)}\n{p.stdout[-20000:]}\n{p.stderr[-5000:]}\n")
    if p.returncode != 0:
        raise RuntimeError(f"blindsearch {args[0]} exited {p.returncode}: "
                           f"{p.stderr.strip()[-300:]}")
    return wall


@contextlib.contextmanager
def _output_to(log: Path) -> Iterator[None]:
    """Run the block with its printed output appended to ``log`` instead of the terminal."""
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out):
            yield
    finally:
        with log.open("a") as f:
            f.write(out.getvalue())


def _alternate(rounds: int, run: Callable[[Path | None], float]
               ) -> tuple[list[float], list[float]]:
    """``run(tree)`` for this commit (tree None) and the baseline, alternated ``rounds``
    times, the baseline first in odd rounds: (ours, baseline) costs."""
    assert BASELINE is not None
    ours, base = [], []
    for r in range(rounds):
        order = [None, BASELINE[0]] if r % 2 == 0 else [BASELINE[0], None]
        for tree in order:
            (ours if tree is None else base).append(run(tree))
    return ours, base


def _vs_baseline(ours: list[float], base: list[float], unit: str, what: str) -> Measured:
    import numpy as np

    ratio = float(np.median(base) / np.median(ours))
    pairs = ", ".join(f"{b:.2f}/{o:.2f}" for o, b in zip(ours, base, strict=True))
    return Measured(ratio, f"{ratio:.2f}x ({BASELINE[1]} over this commit)",
                    f"{what}; {BASELINE[1]}/this commit {unit}, round by round: {pairs}")


def _pct(k: int, n: int) -> str:
    from blindsearch.stats import success_interval

    lo, hi = success_interval(k, n)
    return f"{k}/{n} ({100 * k / max(n, 1):.1f} %, Wilson 95 % {100 * lo:.0f}-{100 * hi:.0f} %)"


# ---------------------------------------------------------------------------- the groups
def g_resampling(quick: bool, log: Path) -> dict[str, Measured]:
    from benchmarks import bench_belief_resampling as b

    r = b.measure()
    low = min(c["speedup"] for c in r["cases"])
    same = all(c["same_ancestors"] for c in r["cases"])
    cases = ", ".join(f"N={c['n']}: {c['ours_us']} vs {c['filterpy_us']} us" for c in r["cases"])
    return {"resampling_10x_filterpy": Measured(
        low if same else float("nan"), f"{low:.1f}x" + ("" if same else " (ancestors differ)"),
        f"filterpy 2 systematic_resample; {cases}")}


def g_belief_step(quick: bool, log: Path) -> dict[str, Measured]:
    from benchmarks import bench_belief_step as b

    reps, ref = (5, 1) if quick else (20, 2)
    r = b.measure(reps, ref)
    with log.open("a") as f:
        f.write(json.dumps(r, indent=1) + "\n")
    ph = r["phases"]
    low = min(p["all_seeds"]["speedup_cpu"] for p in ph)
    floor = max(p["vs_floor"] for p in ph)
    per = ", ".join(f"{p['phase']} {p['ours_cpu_ms']} ms" for p in ph)
    return {
        "belief_step_100x_sklearn": Measured(
            low, f"{low:.0f}x", f"sklearn MeanShift (seeds at every particle) + "
            f"GaussianMixture on the resampled set; ours {per}; {reps} reps",
            note="Against MeanShift's bin_seeding mode: " + ", ".join(
                f"{p['phase']} {p['bin_seeding']['speedup_cpu']:.0f}x" for p in ph)),
        "belief_step_vs_floor": Measured(
            floor, f"{floor:.1f}x", "floor: TouchModel.loglik over the same 1000 particles ("
            + ", ".join(f"{p['phase']} {p['floor_cpu_ms']} ms" for p in ph) + ")",
            note="Per phase: " + ", ".join(f"{p['phase']} {p['vs_floor']}x" for p in ph)
            + ". A step is predict, update (likelihood, recovery re-draws from a pool), "
            "resampling with moves when due, then the belief GMM (mean-shift + EM) and its "
            "entropy; the GMM is most of the distance to the floor."),
    }


def g_belief_agreement(quick: bool, log: Path) -> dict[str, Measured]:
    args = ["--seeds", "0", "--every", "50", "--ref-draws", "2"] if quick else []
    r = _script(log, "bench_belief_agreement", *args, "--workers", "2")
    rep = r["reproducible"]
    setting = (f"{r['snapshots']} snapshots of scripted searches (seeds {r['seeds']}, every "
               f"{r['every']}th step), {r['ref_draws']} reference draws each; {rep['n']} where "
               f"the reference reproduces itself, {rep['agree']} of them within both "
               f"tolerances")
    note = (f"Where the reference does not reproduce itself ({r['not_reproducible']['n']} "
            f"snapshots, in the air and over the table) its own draws differ by up to "
            f"{r['not_reproducible']['mode_self_cm']['max']} cm and "
            f"{r['not_reproducible']['dU_self']['max']} nats.")
    a = r["rates_all"]
    ratio = a["ours_vs_reference"] / max(a["reference_vs_itself"], 1e-9)
    return {
        "belief_agrees_as_reference_itself": Measured(
            ratio, f"{ratio:.2f}x ({100 * a['ours_vs_reference']:.1f} % vs "
            f"{100 * a['reference_vs_itself']:.1f} %)", setting, note, judged=not quick),
        "belief_agreement_reproducible": Measured(
            100 * rep["agree"] / max(rep["n"], 1), f"{rep['agree']} of {rep['n']} (|dU| "
            f"median {rep['dU']['median']}, max {rep['dU']['max']}; heavy-mode distance max "
            f"{rep['mode_cm']['max']} cm)", setting),
    }


def _belief_step_cost(n: int, steps: int) -> float:
    """CPU seconds per step of the scripted search of bench_belief_step at N particles."""
    import numpy as np

    from benchmarks.bench_belief_step import _path
    from blindsearch.belief import BeliefTracker
    from blindsearch.scene import Scene

    scene = Scene.default()
    path = _path()[:steps + 1]
    sens = scene.sensation(path)
    tr = BeliefTracker(scene, n, np.random.default_rng(0), init=scene.start_region("above"))
    c0 = time.process_time()
    for i in range(1, len(path)):
        tr.step(path[i] - path[i - 1], sens[i])
    return (time.process_time() - c0) / (len(path) - 1)


def g_belief_scaling(quick: bool, log: Path) -> dict[str, Measured]:
    from threadpoolctl import threadpool_limits

    sizes = [100, 1000, 3000] if quick else [100, 300, 1000, 3000, 10000]
    steps = 100 if quick else 380
    with threadpool_limits(1):
        costs = [_belief_step_cost(n, steps) for n in sizes]
    e = growth_exponent(sizes, costs)
    top = growth_exponent(sizes[-3:], costs[-3:])
    return {"belief_step_scaling": Measured(
        e, f"{e:.2f} ({top:.2f} over the largest three)",
        f"{steps} steps of the scripted search (air, table, edge, corner); ms a step: "
        + ", ".join(f"N={n}: {1e3 * c:.2f}" for n, c in zip(sizes, costs, strict=True)),
        note="Below 1000 particles the per-step overheads (the GMM's Python calls) dominate "
             "and the growth is sub-linear.")}


def g_reconstruct(quick: bool, log: Path) -> dict[str, Measured]:
    sizes = [10, 20] if quick else [38, 75, 150]
    walls = {}
    for n in sizes:
        r = _script(log, "bench_belief_reconstruct", "--episodes", str(n), "--workers", "2")
        walls[n] = r
    big = walls[sizes[-1]]
    e = growth_exponent(sizes, [walls[n]["wall_s"] for n in sizes])
    extra = {}
    if BASELINE is not None:
        n_ab = 10 if quick else 40
        with tempfile.TemporaryDirectory() as tmp:
            ds = Path(tmp) / "scripted"  # one dataset for both, written by this commit

            def cost(tree: Path | None) -> float:
                return _script(log, "bench_belief_reconstruct", "--episodes", str(n_ab),
                               "--workers", "2", "--keep", str(ds), tree=tree
                               )["cpu_ms_per_step"]

            cost(None)  # writes the dataset; warm caches
            ours, base = _alternate(2, cost)
        extra["reconstruct_vs_baseline"] = _vs_baseline(
            ours, base, "ms CPU a step", f"{n_ab} scripted demonstrations, 2 workers")
    setting = (f"{big['episodes']} demonstrations, {big['steps']} steps, 2 workers, "
               f"{big['cpu_ms_per_step']} ms CPU a step; load {big['loadavg_before'][0]:.1f}")
    full = not quick
    return {
        "reconstruct_150_demos_60s": Measured(big["wall_s"], f"{big['wall_s']:.1f} s", setting,
                                              judged=full),
        "reconstruct_150_demos_30s": Measured(big["wall_s"], f"{big['wall_s']:.1f} s", setting,
                                              judged=full),
        "reconstruct_scaling": Measured(e, f"{e:.2f}", "wall s: " + ", ".join(
            f"{n} demos {walls[n]['wall_s']}" for n in sizes)),
        **extra,
    }


def g_gmr(quick: bool, log: Path) -> dict[str, Measured]:
    from threadpoolctl import threadpool_limits

    from benchmarks import bench_models as b

    with threadpool_limits(1), _output_to(log):
        model, label = b.k101_model()
        single = b.bench_single(model, label)
        batch = b.bench_batch(model, label, 20_000 if quick else 100_000)
    return {
        "dcgmr_query_50us": Measured(
            single["dc_wall_us"], f"{single['dc_wall_us']:.1f} us",
            f"{label}, smooth belief, best of {single['repeats']} repeats of "
            f"{single['calls']} queries (median {single['dc_median_wall_us']:.1f} us: the "
            f"machine's drift); CPU {single['dc_cpu_us']:.1f} us; gmr predict "
            f"{single['gmr_wall_us']:.0f} us"),
        "batched_gmr_3x_gmr": Measured(
            batch["ratio"] if batch["equal"] else float("nan"),
            f"{batch['ratio']:.1f}x" + ("" if batch["equal"] else " (results differ)"),
            f"gmr GMM.predict; {batch['queries']} queries: ours {batch['ours_s']:.3f} s, gmr "
            f"{batch['gmr_s']:.3f} s; max |difference| {batch['max_diff']:.1e}",
            judged=not quick),
    }


def g_fit(quick: bool, log: Path) -> dict[str, Measured]:
    from threadpoolctl import threadpool_limits

    from benchmarks import bench_models as b

    with threadpool_limits(1), _output_to(log):
        em = b.bench_em(4000 if quick else 20_000, 1 if quick else 3)
        fit = b.bench_fit(4000 if quick else 20_000, 10 if quick else 40, 2, 10)
        sizes = [2000, 5000] if quick else [2000, 5000, 20_000, 50_000, 100_000]
        fits = {n: (fit if n == fit["triples"] else b.bench_fit(n, fit["k_max"], 2, 10))
                for n in sizes}
    fsetting = (f"{fit['triples']} synthetic triples, K = 1..{fit['k_max']} a segment, "
                f"patience 10, 2 workers: total K {fit['total_k']}; sweep {fit['sweep_s']:.1f} "
                f"s, restarts {fit['restarts_s']:.1f} s, final EM {fit['final_em_s']:.1f} s")
    e = growth_exponent(sizes, [fits[n]["wall_s"] for n in sizes])
    extra = {}
    if BASELINE is not None:
        n_ab, k_ab = (4000, 10) if quick else (20_000, 40)
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "fit.json"

            def wall(tree: Path | None) -> float:
                return _script(log, "bench_models", "--only-fit", "--fit-triples", str(n_ab),
                               "--k-max", str(k_ab), "--json", str(out), json_file=out,
                               tree=tree)["wall_s"]

            ours, base = _alternate(2, wall)
        extra["fit_vs_baseline"] = _vs_baseline(
            ours, base, "s wall", f"{n_ab} synthetic triples, K = 1..{k_ab}, 2 workers")
    return {
        **extra,
        "fit_20k_triples_120s": Measured(fit["wall_s"], f"{fit['wall_s']:.1f} s", fsetting,
                                         judged=not quick),
        "fit_default_30s": Measured(fit["wall_s"], f"{fit['wall_s']:.1f} s", fsetting,
                                    judged=not quick),
        "em_vs_sklearn": Measured(
            em["min_ratio"], f"{em['min_ratio']:.1f}x", "; ".join(
                f"{r['fit']}: {r['sk_s']:.2f}/{r['ours_s']:.2f} s" for r in em["rows"])
            + f"; iterations {'the same' if em['same_iterations'] else 'differ'}, largest "
            f"parameter difference {em['max_diff']:.0e}", judged=not quick),
        "fit_scaling": Measured(e, f"{e:.2f}", "wall s: " + ", ".join(
            f"{n}: {fits[n]['wall_s']:.1f}" for n in sizes)),
    }


def g_wam(quick: bool, log: Path) -> dict[str, Measured]:
    from benchmarks import bench_wam as b

    r = b.measure(1000 if quick else 5000, 100 if quick else 500)
    ratio = r["physics"] / r["ours"]
    return {"wam_vs_physics_floor": Measured(
        ratio, f"{ratio:.2f}x", f"MuJoCo {r['mujoco']}: raw mj_step {1e6 / r['physics']:.1f} "
        f"us, ours {1e6 / r['ours']:.1f} us, the naive law {1e6 / r['naive']:.1f} us a step "
        f"(ours {r['ours'] / r['naive']:.1f}x faster); a 10 ms control period "
        f"{1e3 / r['command_free']:.2f} ms in free space, {1e3 / r['command_sliding']:.2f} "
        "ms sliding",
        note="The impedance law (Jacobian, the task-space inertia and its nullspace "
             "projection, one Cholesky) runs in Python at every 1 ms step: about 40 us of "
             "numpy calls on 3- to 7-vectors, where mj_step itself takes ~8 us.")}


def g_loop(quick: bool, log: Path) -> dict[str, Measured]:
    from threadpoolctl import threadpool_limits

    from benchmarks import bench_loop as b
    from blindsearch.control import make_controller
    from blindsearch.control.loop import ROBOT_SUMMARY_HOLD
    from blindsearch.control.rollout import load_policy
    from blindsearch.scene import Scene

    scene = Scene.default()
    model = load_policy(str(MODEL))
    seconds = 5.0 if quick else 20.0
    holds = (0, ROBOT_SUMMARY_HOLD)
    rows: dict[tuple[str, int], list[dict]] = {}
    with threadpool_limits(1):
        b.one_run(make_controller("greedy", scene=scene), scene, "front", 0, 1000, 2, 0.05,
                  "wam")  # imports, IK set-up: start-up, not loop cost
        for cname in ("gmr", "greedy"):
            for i, region in enumerate(r.name for r in scene.start_regions):
                for h in holds:  # interleaved
                    c = make_controller(cname, model=model, scene=scene)
                    rows.setdefault((cname, h), []).append(
                        b.one_run(c, scene, region, 100 * i, 1000, 2, seconds, "wam", None, h))
    tot = {k: {f: sum(r[f] for r in v) for f in v[0] if f != "digest"}
           for k, v in rows.items()}
    rtf = {k: t["sim"] / t["cpu"] for k, t in tot.items()}
    d = ROBOT_SUMMARY_HOLD
    low = min(rtf[("gmr", d)], rtf[("greedy", d)])
    g = tot[("gmr", d)]
    per = 1000.0 / g["steps"]
    split = {k: g[k] * per for k in ("physics", "filter", "gmm", "controller")}
    split["other"] = g["cpu"] * per - sum(split.values())
    wam = {}
    try:
        from benchmarks import bench_wam

        wam = bench_wam.measure(2000, 10)
    except Exception:  # noqa: BLE001 - the floor is a diagnostic
        pass
    floor_ms = 10 * 1e3 / wam["physics"] if wam else float("nan")
    extra = {}
    if BASELINE is not None:
        digests: set[tuple[str, ...]] = set()  # every round's, of both commits

        def cost(tree: Path | None) -> float:
            r = _script(log, "bench_loop", "--model", str(MODEL), "--seconds",
                        "3" if quick else "10", "--belief-every", "2", "--controllers",
                        "gmr,greedy", "--summary-hold", str(d), "--json", tree=tree)["rows"]
            digests.add(tuple(x for row in r for x in row["digests"]))
            return sum(row["cpu"] for row in r) * 1e3 / sum(row["steps"] for row in r)

        ours, base = _alternate(2, cost)
        same = len(digests) == 1
        m = _vs_baseline(ours, base, "ms CPU a period",
                         f"gmr and greedy, one run a start region x {3 if quick else 10} s, "
                         f"summary hold {d}; trajectories identical: {same}")
        extra["loop_vs_baseline"] = m
    setting = (f"{len(rows[('gmr', d)])} runs a controller (one a start region) x "
               f"{seconds:g} s, data/policy_model, summary hold {d}: gmr "
               f"{rtf[('gmr', d)]:.2f}x, greedy {rtf[('greedy', d)]:.2f}x")
    note = ("Per control period (10 ms simulated), gmr: " + ", ".join(
        f"{k} {v:.2f} ms" for k, v in split.items())
        + f" = {g['cpu'] * per:.2f} ms. Refitting the belief GMM at every step (hold 0, the "
        f"exact summary): gmr {rtf[('gmr', 0)]:.2f}x, greedy {rtf[('greedy', 0)]:.2f}x.")
    return {
        "loop_2x_realtime": Measured(low, f"{low:.2f}x", setting, note, judged=not quick),
        "loop_5x_realtime": Measured(low, f"{low:.2f}x", setting, note, judged=not quick),
        "loop_physics_vs_floor": Measured(
            split["physics"] / floor_ms, f"{split['physics'] / floor_ms:.1f}x",
            f"physics {split['physics']:.2f} ms a period (10 controlled 1 ms steps, contact "
            f"scan, touch, odometry) against 10 raw mj_step {floor_ms:.2f} ms"),
        **extra,
    }


def g_workers(quick: bool, log: Path) -> dict[str, Measured]:
    from blindsearch.evaluate import EvaluationConfig, build_tasks, run_task
    from blindsearch.parallel import map_tasks

    runs = 4 if quick else 8
    cfg = EvaluationConfig(controllers=("greedy",), runs=runs, region_runs=0, ablation_runs=0,
                           teleport_runs=0, random_places=0, time_budget=10.0)
    shared = {"config": cfg.to_dict(), "models": {"model": None, "reference": None}}
    tasks = [(t, shared) for t in build_tasks(cfg)]
    walls = {}
    for w in (1, 2, 1, 2):  # interleaved; the better of two each
        t0 = time.perf_counter()
        map_tasks(run_task, tasks, workers=w)
        walls[w] = min(walls.get(w, float("inf")), time.perf_counter() - t0)
    s = walls[1] / walls[2]
    return {"rollout_workers_scaling": Measured(
        s, f"{s:.2f}x on 2 workers", f"{runs} greedy WAM runs x 10 s (blindsearch.evaluate "
        f"tasks): 1 worker {walls[1]:.1f} s, 2 workers {walls[2]:.1f} s, on "
        f"{os.cpu_count()} cores")}


def g_viz(quick: bool, log: Path) -> dict[str, Measured]:
    from benchmarks import bench_viz as b

    with _output_to(log):
        r = b.measure(2000, 1000, 80, 1 if quick else 3)
    return {"rrd_2000_steps_few_seconds": Measured(
        r["ours_s"], f"{r['ours_s']:.2f} s", f"best of {r['repeat']}; the row-wise peer "
        f"(set_time + log a step) {r['peer_s']:.2f} s, {r['peer_s'] / r['ours_s']:.1f}x; "
        f"file {r['size_mb']:.1f} MB")}


def g_synth(quick: bool, log: Path) -> dict[str, Measured]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "synth.json"
        args = ["--work", str(Path(tmp) / "w"), "--out", str(out)]
        r = _script(log, "bench_synth", *args, *(["--skip-fit"] if quick else []),
                    json_file=out)
    s, rec = r["summary"], r["reconstruction"]
    w = max(r["synth_wall_s"])
    edge = s["edge_time_fraction_by_risk"]
    gap = 100 * (edge.get("averse", float("nan")) - edge.get("prone", float("nan")))
    err, dead = (100 * rec[k] for k in ("median_reconstruction_to_belief_m",
                                         "median_dead_reckoning_to_belief_m"))
    res = {
        "synth_default_under_a_minute": Measured(
            w if r["deterministic"] else float("nan"), f"{w:.1f} s" + (
                "" if r["deterministic"] else " (runs differ)"),
            f"two runs, seed 0, {s['frames']} frames; identical: {r['deterministic']}"),
        "synth_success_95pct": Measured(100 * s["success_rate"],
                                        f"{100 * s['success_rate']:.1f} %",
                                        f"episodes by region {s['episodes_by_region']}"),
        "synth_risk_averse_edge_time": Measured(
            gap, f"{gap:.0f} pts", "median share of on-table time near the rim: " + ", ".join(
                f"{k} {100 * v:.0f} %" for k, v in sorted(edge.items()))),
        "reconstruction_beats_dead_reckoning": Measured(
            err - dead, f"{err:.2f} cm vs {dead:.2f} cm",
            f"blindsearch belief on the synthetic dataset ({rec['steps']} steps), against "
            "dead reckoning from the start region's centre"),
    }
    if "learnability" in r:
        lt = r["learnability"]
        a = lt["per_phase"]["table"]["median_deg"]
        res["learnability_table_30deg"] = Measured(
            a, f"{a:.1f} deg", f"{lt['test_episodes']} held-out episodes, plain GMR of a fit "
            f"on the other {lt['train_episodes']}; greedy "
            f"{lt['per_phase']['table']['greedy_median_deg']:.1f} deg")
    return res


def g_closed_loop(quick: bool, log: Path) -> dict[str, Measured]:
    from blindsearch.control import run_rollouts
    from blindsearch.scene import Scene

    scene = Scene.default()
    runs = 8 if quick else 40
    with tempfile.TemporaryDirectory() as tmp:
        t = run_rollouts(str(MODEL), "gmr", runs, Path(tmp) / "r", scene=scene, seed=1,
                         workers=2, arm="wam")
    per = {}
    for r in (r.name for r in scene.start_regions):
        d = t[t["start_region"] == r]
        per[r] = (int(d["reached"].sum()), len(d))
    low = min(100 * k / n for k, n in per.values())
    return {"gmr_wam_90pct_each_region": Measured(
        low, f"{low:.0f} %", f"{runs} runs (the regions in turn), seed 1: " + ", ".join(
            f"{r} {k}/{n}" for r, (k, n) in per.items()) + "; all "
        + _pct(sum(k for k, _ in per.values()), runs), judged=not quick)}


def g_localisation(quick: bool, log: Path) -> dict[str, Measured]:
    r = _script(log, "bench_belief_localisation", "--seeds", "10" if quick else "200",
                "--workers", "2", "--json")
    rows = [x for x in r["rows"] if x["filter"] == "default"]
    low = min(rows, key=lambda x: x["rate"])
    return {"localisation_99pct_200_seeds": Measured(
        100 * low["rate"], f"{100 * low['rate']:.1f} % ({low['prior']})",
        "; ".join(f"{x['prior']} {_pct(x['within_2cm'], x['runs'])}" for x in rows),
        judged=not quick)}


def g_teleport(quick: bool, log: Path) -> dict[str, Measured]:
    with tempfile.TemporaryDirectory() as tmp:
        r = _script(log, "teleport_study", "--runs", "1" if quick else "50", "--random",
                    "2" if quick else "20", "--out", str(Path(tmp) / "t"), "--json")
    t = r["total"]
    causes: dict[str, int] = {}
    for f in r["failures"]:
        causes[str(f.get("failure"))] = causes.get(str(f.get("failure")), 0) + 1
    return {"teleport_recovery_98pct": Measured(
        100 * t["found"] / t["runs"], _pct(t["found"], t["runs"]), "; ".join(
            f"{p['place']} {p['found']}/{p['runs']}" for p in r["places"]),
        note=("Failures by cause: " + ", ".join(f"{k} {v}" for k, v in causes.items())
              + "; where they end: " + _end_places(r["failures"])) if causes else "",
        judged=not quick)}


def _end_places(failures: list[dict]) -> str:
    """How many failed runs end on the table top, on the workspace floor, elsewhere."""
    from blindsearch.scene import Scene

    scene = Scene.default()
    top, floor = scene.table_top, scene.workspace.lo[2]
    n = {"on the table": 0, "on the workspace floor": 0, "beside the table": 0, "in the air": 0}
    for f in failures:
        z = float(f["end_z"])
        if z <= floor + 0.01:
            n["on the workspace floor"] += 1
        elif z < top - 0.005:
            n["beside the table"] += 1
        elif z <= top + 0.02:
            n["on the table"] += 1
        else:
            n["in the air"] += 1
    return ", ".join(f"{k} {v}" for k, v in n.items())


def g_evaluate_overhead(quick: bool, log: Path) -> dict[str, Measured]:
    from benchmarks import bench_evaluate as b
    from blindsearch.evaluate import EvaluationConfig

    runs = 4 if quick else 250
    cfg = EvaluationConfig(controllers=("greedy", "gmr"), runs=runs, region_runs=0,
                           ablation_runs=0, teleport_runs=0, random_places=0,
                           time_budget=10.0)
    hand = b.by_hand(cfg)
    ours = b.harness(cfg)
    r = ours / hand
    return {"evaluate_500_runs_1p2x_hand_split": Measured(
        r, f"{r:.2f}x", f"{2 * runs} runs (greedy, gmr x {runs} uniform starts, 10 s budget): "
        f"by hand {hand:.0f} s, evaluate --workers 2 {ours:.0f} s", judged=not quick)}


def g_demo(quick: bool, log: Path) -> dict[str, Measured]:
    with tempfile.TemporaryDirectory() as tmp:
        wall = _cli(log, "demo", "--out", str(Path(tmp) / "demo"), *(
            ["--quick"] if quick else []))
    setting = "blindsearch demo" + (" --quick" if quick else "") + " in this environment"
    return {"demo_10min": Measured(wall, f"{wall:.0f} s", setting, judged=not quick),
            "demo_3min": Measured(wall, f"{wall:.0f} s", setting, judged=not quick)}


def g_robustness(quick: bool, log: Path) -> dict[str, Measured]:
    with tempfile.TemporaryDirectory() as tmp:
        fz = Path(tmp) / "fuzz.json"
        _script(log, "fuzz_readers", "--random", "20" if quick else "1000", "--seed", "1",
                "--workers", "2", "--json", str(fz), json_file=fz)
        fuzz = json.loads(fz.read_text())
        fi = Path(tmp) / "faults.json"
        _script(log, "fault_injection", "--random", "0" if quick else "3", "--seed", "1",
                "--json", str(fi), json_file=fi)
        faults = json.loads(fi.read_text())
    t = fuzz["total"]
    kills = sum(c["clean"] + c["other"] for c in faults["commands"])
    other = sum(c["other"] for c in faults["commands"])
    return {
        "fuzz_readers_zero_other": Measured(
            t["other"], str(t["other"]), f"{t['n']} inputs ({fuzz['random_per_reader']} random"
            f" a reader + the structured ones): {t['loaded']} loaded, {t['clean']} clean "
            "errors", judged=not quick),
        "fault_injection_zero_other": Measured(
            other, str(other), f"{kills} kills over {len(faults['commands'])} commands (at "
            f"each write and {faults['random_per_scenario']} random times)",
            judged=not quick),
    }


@dataclass(frozen=True)
class Group:
    """A benchmark run, the bars it measures (in the table's order), its minutes (quick,
    full; on 2 cores) and what it measures, in words."""

    name: str
    run: Callable[[bool, Path], dict[str, Measured]]
    bars: tuple[str, ...]
    minutes: tuple[float, float]
    what: str


GROUPS: dict[str, Group] = {g.name: g for g in [
    Group("resampling", g_resampling, ("resampling_10x_filterpy",),
          (0.2, 0.2), "systematic resampling vs filterpy"),
    Group("belief_step", g_belief_step, ("belief_step_100x_sklearn", "belief_step_vs_floor"),
          (0.5, 2), "one belief step vs scikit-learn, vs numpy"),
    Group("belief_scaling", g_belief_scaling, ("belief_step_scaling",),
          (0.5, 3), "belief step against particles"),
    Group("gmr", g_gmr, ("dcgmr_query_50us", "batched_gmr_3x_gmr"),
          (0.5, 1), "GMR queries vs the gmr package"),
    Group("fit", g_fit, ("fit_20k_triples_120s", "fit_default_30s", "em_vs_sklearn", "fit_scaling",
                         "fit_vs_baseline"),
          (1, 11), "the policy fit, its scaling"),
    Group("wam", g_wam, ("wam_vs_physics_floor",),
          (0.2, 0.5), "the WAM step vs raw mj_step"),
    Group("loop", g_loop, ("loop_2x_realtime", "loop_5x_realtime", "loop_physics_vs_floor",
                           "loop_vs_baseline"),
          (1, 5), "the closed loop against real time, its split"),
    Group("workers", g_workers, ("rollout_workers_scaling",),
          (1, 2), "rollouts on 1 and 2 workers"),
    Group("viz", g_viz, ("rrd_2000_steps_few_seconds",),
          (0.3, 1), "the Rerun recording vs row-wise logging"),
    Group("reconstruct", g_reconstruct, ("reconstruct_150_demos_60s",
                                         "reconstruct_150_demos_30s", "reconstruct_scaling",
                                         "reconstruct_vs_baseline"),
          (1, 4), "belief reconstruction, its scaling"),
    Group("belief_agreement", g_belief_agreement, ("belief_agrees_as_reference_itself",
                                                   "belief_agreement_reproducible"),
          (1, 12), "belief GMM vs scikit-learn"),
    Group("synth", g_synth, ("synth_default_under_a_minute", "synth_success_95pct",
                             "synth_risk_averse_edge_time",
                             "reconstruction_beats_dead_reckoning", "learnability_table_30deg"),
          (2, 7), "synthetic demonstrators"),
    Group("demo", g_demo, ("demo_10min", "demo_3min"),
          (3, 8), "blindsearch demo"),
    Group("robustness", g_robustness, ("fuzz_readers_zero_other", "fault_injection_zero_other"),
          (2, 12), "fuzzed readers, killed commands"),
    Group("localisation", g_localisation, ("localisation_99pct_200_seeds",),
          (1, 17), "localisation from broad priors"),
    Group("closed_loop", g_closed_loop, ("gmr_wam_90pct_each_region",),
          (3, 45), "gmr on the WAM from each region"),
    Group("teleport", g_teleport, ("teleport_recovery_98pct",),
          (3, 60), "false beliefs: the teleport study"),
    Group("evaluate_overhead", g_evaluate_overhead, ("evaluate_500_runs_1p2x_hand_split",),
          (2, 90), "evaluate vs a hand split"),
]}


# ---------------------------------------------------------------------------- records
def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{os.cpu_count()} cores, {cpu}, {platform.system()} {platform.release()}"


def commit() -> str:
    from blindsearch.provenance import git_commit

    c = git_commit()
    return "-" if c is None else c[:7] + ("-dirty" if c.endswith("-dirty") else "")


def load_results(path: Path) -> dict[str, Any]:
    if path.is_file():
        return json.loads(path.read_text())
    return {"bars": {}}


def record(results: dict[str, Any], group: str, quick: bool, measured: dict[str, Measured],
           seconds: float, load: tuple[float, float]) -> None:
    """Put a group's measurements into ``results`` (under "quick" or "full")."""
    stamp = {"group": group, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
             "commit": commit(), "machine": machine(), "group_seconds": round(seconds),
             "load": [round(x, 1) for x in load]}
    for bar_id, m in measured.items():
        met = BARS[bar_id].met(m.value) if m.judged else None
        results["bars"].setdefault(bar_id, {})["quick" if quick else "full"] = {
            "value": m.value, "shown": m.shown, "setting": m.setting, "note": m.note,
            "judged": m.judged, "met": met, **stamp}


def error_entry(results: dict[str, Any], group: str, quick: bool, err: str) -> None:
    """Every bar of a group that failed: an error row, not met."""
    record(results, group, quick, {b: Measured(None, "error", err[:300]) for b in bars_of(group)},
           0.0, ())
    for b in bars_of(group):
        results["bars"][b]["quick" if quick else "full"]["met"] = False


MANUAL = {"loop_no_slower_than_before"}
"""Bars measured once, at the change they guard, against code the suite does not run (a
commit before an API it uses); their entry in results.json is kept as written."""


def bars_of(group: str) -> tuple[str, ...]:
    return GROUPS[group].bars


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def render(results: dict[str, Any]) -> str:
    """RESULTS.md from ``results``: the table, then the notes, then how to regenerate."""
    order = [b for g in GROUPS for b in bars_of(g)] + sorted(MANUAL)
    lines = [
        "# Benchmark results",
        "",
        "The current figure of every bar the issues name, regenerated by `python -m "
        "benchmarks` from `benchmarks/results.json` (`--only GROUP` reruns one group; the "
        "other rows keep their own date and commit; `--quick` runs every group small and "
        "its figures are shown only where no full one exists; a run smaller than the size a "
        "bar is stated for is not judged). Each row's peer ran in the "
        "same process, BLAS pinned to one thread; on this shared machine a wall time also "
        "counts the other jobs' load (the load average is kept in results.json). History "
        "is in git.",
        "",
        "| bar | issue | measured | target | met | what ran, and the peer | group | date | "
        "commit |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    notes = []
    machines: dict[str, int] = {}
    for bar_id in order:
        bar = BARS[bar_id]
        rec = results["bars"].get(bar_id, {})
        e = rec.get("full") or rec.get("quick")
        if e is None:
            lines.append(f"| {_cell(bar.what)} | {bar.issues} | not measured yet | "
                         f"{bar.target} | - | | {_group_of(bar_id)} | | |")
            continue
        quick = "full" not in rec
        met = {True: "**met**", False: "**not met**", None: "-"}[e["met"]]
        if not e["judged"]:
            met = "- (smaller run)"
        m = machines.setdefault(e["machine"], len(machines) + 1)
        lines.append(
            f"| {_cell(bar.what)} | {bar.issues} | {_cell(e['shown'])}"
            f"{' (quick)' if quick else ''} | {bar.target} | {met} | {_cell(e['setting'])} | "
            f"{e['group']}{'†' if e.get('source') else ''} | {e['date'][:10]} | "
            f"{e['commit']} (m{m}) |")
        if e.get("note"):
            notes.append(f"- **{bar_id}**: {e['note']}")
    lines += ["", "† Not the group's own run (its `source` in results.json): a figure "
              "recorded before this command existed (`git show e6f6009:benchmarks/RESULTS.md`"
              ") or measured with `blindsearch evaluate`; the group's next run replaces it.",
              "", "## Notes", "", *notes, "", "## Machines", ""]
    lines += [f"- m{i}: {name}" for name, i in machines.items()]
    lines += ["", "## Groups", "",
              "| group | measures | minutes (quick, full; 2 cores) |", "|---|---|---|"]
    lines += [f"| {g.name} | {g.what} | {g.minutes[0]:g}, {g.minutes[1]:g} |"
              for g in GROUPS.values()]
    return "\n".join(lines) + "\n"


def _group_of(bar_id: str) -> str:
    for g in GROUPS.values():
        if bar_id in g.bars:
            return g.name
    return "(manual)"


def write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def dump(results: dict[str, Any]) -> str:
    return json.dumps(results, indent=1, sort_keys=True, default=_json_default) + "\n"


def _json_default(v: Any) -> Any:
    try:
        return float(v)
    except (TypeError, ValueError):
        return str(v)
