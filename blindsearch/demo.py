"""``blindsearch demo``: the whole pipeline on built-in defaults, from a fresh install.

1. **synth**: simulated blind demonstrators on the default scene -> a dataset;
2. **belief**: reconstruct each demonstrator's belief -> training triples;
3. **fit**: the segmented, BIC-selected 7-D policy GMM;
4. **rollout**: a few closed-loop runs per controller (gmr, gmr-plain, greedy, hybrid,
   infogain; and the authors' ``model_full`` with ``--reference-model DIR``), one start
   region after another, on the simulated WAM (or ``--arm point``);
5. a short table (success rate, median path length and time of the successful runs, wall
   time per controller) and where everything was written.

Everything goes under ``--out`` (default ``blindsearch-demo``), built under a temporary
sibling and moved into place at the end, with ``config.json`` (the resolved settings).
``--quick`` shrinks every stage (fewer demonstrations, particles, components, runs) for a
smoke test. Every random choice is seeded from ``--seed``.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from blindsearch.errors import BadInput


@dataclass(frozen=True)
class DemoSettings:
    """Sizes of every stage (the defaults are the full demo; :meth:`quick` the smoke test).

    ``subjects x trials`` demonstrations (regions rotating), ``particles`` for both the
    reconstruction and the robot's filter, policy K up to ``k_max`` per segment,
    ``runs_per_region`` runs per start region per controller, ``time_budget`` simulated
    seconds per run.
    """

    subjects: int = 8
    trials: int = 8
    particles: int = 500
    k_max: int = 20
    runs_per_region: int = 1
    time_budget: float = 90.0
    belief_every: int = 2

    @classmethod
    def quick(cls) -> DemoSettings:
        return cls(subjects=3, trials=4, particles=150, k_max=6, runs_per_region=1,
                   time_budget=20.0, belief_every=4)


DEMO_CONTROLLERS = ("gmr", "gmr-plain", "greedy", "hybrid", "infogain")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``demo`` to the ``blindsearch`` command line."""
    p = subparsers.add_parser(
        "demo", help="the whole pipeline on built-in defaults (synth -> belief -> fit -> "
                     "rollouts), with a summary table",
        description="Synthesise blind demonstrations, reconstruct their beliefs, fit the "
                    "policy, run a few closed-loop searches per controller and print a "
                    "table. Needs no input file.")
    p.add_argument("--out", type=Path, default=Path("blindsearch-demo"),
                   help="output directory (default ./blindsearch-demo; replaced)")
    p.add_argument("--reference-model", type=Path, default=None, metavar="DIR",
                   help="also run the authors' model (a folder with mu/sigma/pi.txt, "
                        "e.g. .../chambrier2013/model_full)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--quick", action="store_true", help="a much smaller, faster run")
    p.add_argument("--workers", type=int, default=0,
                   help="worker processes (0: all cores; default)")
    p.add_argument("--arm", choices=("wam", "point"), default=None,
                   help="embodiment for the rollouts (default: the WAM when available)")
    p.add_argument("--runs-per-region", type=int, default=None,
                   help="rollouts per start region and controller (default 1)")
    p.set_defaults(func=cmd_demo)


def _synthesise(scene: Any, settings: DemoSettings, seed: int, workers: int | None,
                out: Path) -> Path:
    """Synthetic demonstrations -> ``out`` (a dataset directory)."""
    import blindsearch.synth as synth

    if hasattr(synth, "synthesize"):
        synth.synthesize(out, scene=scene, subjects=settings.subjects, trials=settings.trials,
                         seed=seed, workers=workers)
        return out
    from blindsearch.ingest.dataset import EpisodeRecord, write_dataset
    from blindsearch.synth.protocol import ProtocolParams, simulate

    params = ProtocolParams(subjects=settings.subjects, trials=settings.trials)
    episodes = simulate(scene, params, seed=seed, workers=workers)
    write_dataset(out, [EpisodeRecord(f, m) for f, m in episodes], fps=params.fps,
                  scene=scene, extra_info={"source": "blindsearch demo (synth)",
                                           "seed": seed})
    return out


def run_demo(out: str | Path, *, reference_model: str | Path | None = None, seed: int = 0,
             quick: bool = False, workers: int | None = 0, arm: str | None = None,
             runs_per_region: int | None = None, settings: DemoSettings | None = None,
             log: Any = None) -> Any:
    """Run the demo pipeline into ``out``; returns the summary table (a DataFrame).

    ``settings`` overrides the stage sizes (default :class:`DemoSettings`, or
    :meth:`DemoSettings.quick` with ``quick``); ``log`` is a callable for progress lines
    (default: print to stderr).
    """
    import pandas as pd

    from blindsearch.belief.reconstruct import reconstruct_dataset
    from blindsearch.control.loop import default_arm
    from blindsearch.control.rollout import aggregate, run_rollouts
    from blindsearch.models import fit_policy, import_chambrier, save
    from blindsearch.outputs import atomic_directory, write_config
    from blindsearch.scene import Scene

    say = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    if settings is None:
        settings = DemoSettings.quick() if quick else DemoSettings()
    if runs_per_region is not None:
        if runs_per_region < 1:
            raise BadInput("--runs-per-region must be at least 1")
        settings = replace(settings, runs_per_region=runs_per_region)
    ref = None
    if reference_model is not None:
        ref = Path(reference_model)
        if not (ref / "mu.txt").is_file() and not (ref / "mu.mat").is_file():
            raise BadInput("not an authors' model folder (no mu.txt)", ref)
    arm = arm or default_arm()
    scene = Scene.default()
    out = Path(out)
    times: dict[str, float] = {}
    tables = []
    with atomic_directory(out) as tmp:
        t0 = time.perf_counter()
        say(f"[1/4] synth: {settings.subjects} subjects x {settings.trials} trials")
        ds = _synthesise(scene, settings, seed, workers, tmp / "dataset")
        times["synth"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        say(f"[2/4] belief: reconstructing with {settings.particles} particles")
        triples = reconstruct_dataset(ds, tmp / "triples.parquet",
                                      n_particles=settings.particles, seed=seed,
                                      workers=workers, show_progress=False)
        times["belief"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        say(f"[3/4] fit: policy GMM, K up to {settings.k_max} per segment")
        model, report = fit_policy(triples, k_max=settings.k_max, seed=seed, workers=workers,
                                   scene_name=scene.name,
                                   source=str(tmp / "triples.parquet"))
        save(model, tmp / "model")
        times["fit"] = time.perf_counter() - t0
        say(f"      {model.n_components} components")

        runs = settings.runs_per_region * len(scene.start_regions)
        episode = {"n_particles": settings.particles, "time_budget": settings.time_budget,
                   "belief_every": settings.belief_every}
        jobs: list[tuple[str, str, Any]] = [(c, c, tmp / "model") for c in DEMO_CONTROLLERS]
        if ref is not None:
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                authors = import_chambrier(ref)
            save(authors, tmp / "reference_model")
            jobs.append(("gmr (authors' model)", "gmr", tmp / "reference_model"))
        say(f"[4/4] rollouts: {runs} per controller on the {arm}")
        for label, name, model_dir in jobs:
            t0 = time.perf_counter()
            dirname = "rollouts/" + (name if label == name else "gmr-reference")
            tab = run_rollouts(str(model_dir) if name in ("gmr", "gmr-plain", "hybrid")
                               else None, name, runs, tmp / dirname, scene=scene, seed=seed,
                               workers=workers, arm=arm, episode=episode)
            wall = time.perf_counter() - t0
            agg = aggregate(tab)
            agg["controller"] = label
            agg["wall_s"] = wall
            tables.append(agg)
            say(f"      {label}: {int(tab['reached'].sum())}/{len(tab)} reached "
                f"({wall:.0f} s)")
        times["rollouts"] = sum(float(t["wall_s"].iloc[0]) for t in tables)
        table = pd.concat(tables, ignore_index=True)
        from blindsearch.outputs import atomic_path

        with atomic_path(tmp / "summary.csv") as f:
            table.to_csv(f, index=False)
        write_config(tmp, {"command": "demo", "seed": seed, "quick": quick, "arm": arm,
                           "settings": settings.__dict__, "workers": workers,
                           "reference_model": str(ref) if ref else None,
                           "controllers": [j[0] for j in jobs], "stage_seconds": times,
                           "policy_components": model.n_components,
                           "fit_report": report.to_dict() if hasattr(report, "to_dict")
                           else None})
    return table


def format_table(table: Any) -> str:
    """The demo's summary table as fixed-width text."""
    lines = [f"{'controller':<22} {'runs':>4} {'success':>8} {'median path':>12} "
             f"{'median time':>12} {'wall':>7}"]
    for _, r in table.iterrows():
        path = "-" if r["median_path_m"] != r["median_path_m"] else f"{r['median_path_m']:.2f} m"
        tm = "-" if r["median_time_s"] != r["median_time_s"] else f"{r['median_time_s']:.1f} s"
        lines.append(f"{r['controller']:<22} {int(r['runs']):>4} {r['success']:>7.0%} "
                     f"{path:>12} {tm:>12} {r['wall_s']:>6.0f}s")
    return "\n".join(lines)


def cmd_demo(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    table = run_demo(args.out, reference_model=args.reference_model, seed=args.seed,
                     quick=args.quick, workers=args.workers, arm=args.arm,
                     runs_per_region=args.runs_per_region)
    print(format_table(table))
    out = args.out
    print(f"\nwrote {out}/ in {time.perf_counter() - t0:.0f} s:\n"
          f"  {out}/dataset/            synthetic demonstrations (blindsearch info {out}/dataset)\n"
          f"  {out}/triples.parquet     reconstructed beliefs (training triples)\n"
          f"  {out}/model/              the fitted policy (blindsearch view {out}/model)\n"
          f"  {out}/rollouts/<controller>/  runs: trajectories.png, summary.parquet, run_*/\n"
          f"  {out}/summary.csv         the table above")
    return 0
